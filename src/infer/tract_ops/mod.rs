//! Faster ops of ours for the tract ops and op chains that cost our networks most (`bench
//! profile` shows where tract's time goes; docs/PERFORMANCE.md). Three ways in: swapped in
//! after tract's declutter pass ([`swap_ours`]: pools, PReLU, depthwise convolutions, f32
//! first convolutions on AMX-BF16 or AVX-512), before it ([`swap_before_declutter`]: 1 × 1 convolutions, which
//! the pass turns into matrix products), or written into the ONNX graph before tract parses it
//! as a node only our [`register`] makes loadable ([`fuse_dynamic_int8`]). Each
//! computes the values of what it replaces, so the ONNX files, their specs and the parity
//! fixtures stay those of the conversion; rten gets the graph as it is.

mod bf16_conv;
mod depthwise;
mod max_pool;
mod pointwise;
mod prelu;
mod quant_conv;
mod stem_conv;

pub(super) use quant_conv::{fuse_dynamic_int8, register};

use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;

/// How many nodes of each kind [`swap_ours`] replaced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Swapped {
    pub pools: usize,
    pub row_pools: usize,
    pub prelus: usize,
    pub depthwise: usize,
    pub bf16_convs: usize,
    pub stem_convs: usize,
}

/// Swaps every node one of our ops covers, in a decluttered model.
pub(super) fn swap_ours(model: &mut TypedModel) -> TractResult<Swapped> {
    Ok(Swapped {
        pools: max_pool::swap_max_pools(model)?,
        row_pools: max_pool::swap_row_pools(model)?,
        prelus: prelu::swap_prelus(model)?,
        depthwise: depthwise::swap_depthwise(model)?,
        bf16_convs: bf16_conv::swap_bf16_convs(model)?,
        // After `Bf16Conv`, which takes the same convolutions on AMX-BF16.
        stem_convs: stem_conv::swap_stem_convs(model)?,
    })
}

/// Swaps, in a typed model not yet decluttered, the nodes whose op of ours must see them
/// before the declutter pass rewrites them: 1 × 1 convolutions. How many.
pub(super) fn swap_before_declutter(model: &mut TypedModel) -> TractResult<usize> {
    pointwise::swap_pointwise(model)
}

/// Replaces each node `op_for` gives an op for by that op, on the node's first input (an op of
/// ours holds the node's constants: a convolution's weights); how many.
fn swap_each<O: TypedOp>(
    model: &mut TypedModel,
    op_for: impl Fn(&TypedModel, &TypedNode) -> TractResult<Option<O>>,
) -> TractResult<usize> {
    let mut swapped = 0;
    for id in 0..model.nodes.len() {
        let node = &model.nodes[id];
        let Some(op) = op_for(model, node)? else {
            continue;
        };
        let patch = TypedModelPatch::replace_single_op(model, node, &node.inputs[..1], op)?;
        patch.apply(model)?;
        swapped += 1;
    }
    Ok(swapped)
}

/// What an f32 NCHW convolution node of tract's declutter holds, when its weights (OIHW) and
/// bias are constants and it has no dilation: where the convolution ops of ours start.
struct ConstConv {
    /// The input `[c, h, w]` (one image).
    image: [usize; 3],
    group: usize,
    c_out: usize,
    kernel: [usize; 2],
    strides: [usize; 2],
    /// `[top, left, bottom, right]`.
    pads: [usize; 4],
    weights: Vec<f32>,
    /// One per output channel.
    bias: Vec<f32>,
}

/// `node` as a [`ConstConv`], or `None` when it is not one.
fn const_conv(model: &TypedModel, node: &TypedNode) -> TractResult<Option<ConstConv>> {
    use tract_onnx::tract_core::ops::cnn::{Conv, KernelFormat};
    use tract_onnx::tract_core::ops::nn::DataFormat;
    let Some(conv) = node.op_as::<Conv>() else {
        return Ok(None);
    };
    let spec = &conv.pool_spec;
    let fact = model.outlet_fact(node.inputs[0])?;
    let Some(shape) = fact.shape.as_concrete() else {
        return Ok(None);
    };
    let (kernel, bias) = (constant(model, node.inputs[1])?, constant(model, node.inputs[2])?);
    let (Some(kernel), Some(bias)) = (kernel, bias) else {
        return Ok(None);
    };
    if fact.datum_type != f32::datum_type()
        || conv.q_params.is_some()
        || conv.kernel_fmt != KernelFormat::OIHW
        || spec.data_format != DataFormat::NCHW
        || shape.len() != 4
        || spec.kernel_shape.len() != 2
        || spec.dilations().iter().any(|&d| d != 1)
        || kernel.datum_type() != f32::datum_type()
        || bias.datum_type() != f32::datum_type()
    {
        return Ok(None);
    }
    let (strides, dims) = (spec.strides(), spec.computed_padding(&shape[2..]));
    let c_out = conv.output_channels();
    let bias = bias.try_as_plain_ram()?;
    let bias = bias.as_slice::<f32>()?;
    Ok(Some(ConstConv {
        image: [shape[1], shape[2], shape[3]],
        group: conv.group,
        c_out,
        kernel: [spec.kernel_shape[0], spec.kernel_shape[1]],
        strides: [strides[0], strides[1]],
        pads: [
            dims[0].pad_before,
            dims[1].pad_before,
            dims[0].pad_after,
            dims[1].pad_after,
        ],
        weights: kernel.try_as_plain_ram()?.as_slice::<f32>()?.to_vec(),
        bias: match bias.len() {
            1 => vec![bias[0]; c_out],
            _ => bias.to_vec(),
        },
    }))
}

/// A convolution's shape: input `[c_in, h, w]`, kernel `kh × kw`, strides, pads `[top, left,
/// bottom, right]` (zeros). `Bf16Conv`'s and `StemConv`'s.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub(super) struct ConvGeometry {
    pub c_in: usize,
    pub h: usize,
    pub w: usize,
    pub kernel: [usize; 2],
    pub strides: [usize; 2],
    pub pads: [usize; 4],
}

impl ConvGeometry {
    /// The padded input's `[rows, columns]`.
    fn padded(&self) -> [usize; 2] {
        [
            self.h + self.pads[0] + self.pads[2],
            self.w + self.pads[1] + self.pads[3],
        ]
    }

    /// The output's `[rows, columns]`, `None` where the kernel does not fit the padded input.
    fn output(&self) -> Option<[usize; 2]> {
        let ([hp, wp], [kh, kw], [sy, sx]) = (self.padded(), self.kernel, self.strides);
        (kh > 0 && kw > 0 && hp >= kh && wp >= kw && sy > 0 && sx > 0)
            .then(|| [(hp - kh) / sy + 1, (wp - kw) / sx + 1])
    }
}

/// The constant at `outlet`, also where it still goes through a `Cast` (before declutter, a
/// convolution's bias does: [`swap_before_declutter`]).
fn constant(model: &TypedModel, outlet: OutletId) -> TractResult<Option<Arc<Tensor>>> {
    use tract_onnx::tract_core::ops::cast::Cast;
    if let Some(konst) = &model.outlet_fact(outlet)?.konst {
        return Ok(Some(konst.clone()));
    }
    let node = &model.nodes[outlet.node];
    let (Some(cast), [source]) = (node.op_as::<Cast>(), &node.inputs[..]) else {
        return Ok(None);
    };
    match &model.outlet_fact(*source)?.konst {
        Some(konst) => Ok(Some(konst.cast_to_dt(cast.to)?.into_owned().into_arc_tensor())),
        None => Ok(None),
    }
}

/// An NCHW f32 convolution of ours run image by image: the input checked against the `[c_in,
/// h, w]` the op was built for, each image's `[c_out, oh, ow]` output written by `convolve`.
///
/// # Safety
/// `convolve` writes every value of the output slice it is given (the tensor starts
/// uninitialised; an error drops it unread).
unsafe fn convolve_images(
    op: &str,
    input: &TValue,
    [c_in, h, w]: [usize; 3],
    [c_out, oh, ow]: [usize; 3],
    mut convolve: impl FnMut(&[f32], &mut [f32]) -> TractResult<()>,
) -> TractResult<TVec<TValue>> {
    let shape = input.shape();
    ensure!(
        shape.len() == 4 && shape[1..] == [c_in, h, w],
        "{op} on {shape:?}, built for [_, {c_in}, {h}, {w}]"
    );
    // Safety: the caller's promise.
    let mut output = unsafe { Tensor::uninitialized::<f32>(&[shape[0], c_out, oh, ow])? };
    let data = input.try_as_plain_ram()?;
    let data = data.as_slice::<f32>()?;
    let mut out = output.try_as_plain_ram_mut()?;
    let out = out.as_slice_mut::<f32>()?;
    for (image, result) in data
        .chunks_exact(c_in * h * w)
        .zip(out.chunks_exact_mut(c_out * oh * ow))
    {
        convolve(image, result)?;
    }
    Ok(tvec!(output.into_tvalue()))
}

/// tract's `Op`, `EvalOp` and `TypedOp` for an NCHW f32 convolution of ours run by
/// [`convolve_images`]: `$op` has `image_dims(&self) -> ([c_in, h, w], [c_out, oh, ow])` and
/// `convolve(&self, image, result) -> TractResult<()>`. The caller promises (a `// Safety:`
/// comment at the invocation) that `convolve` writes every value of `result`.
macro_rules! image_convolution_op {
    ($op:ty, $name:literal) => {
        impl Op for $op {
            fn name(&self) -> StaticName {
                $name.into()
            }

            fn info(&self) -> TractResult<Vec<String>> {
                Ok(vec![format!("{self:?}")])
            }

            op_as_typed_op!();
        }

        impl EvalOp for $op {
            op_out_of_plan!();

            fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
                let input = args_1!(inputs);
                let (dims, out) = self.image_dims();
                // Safety: the invocation's promise.
                unsafe {
                    $crate::infer::tract_ops::convolve_images($name, &input, dims, out, |image, result| {
                        self.convolve(image, result)
                    })
                }
            }
        }

        impl TypedOp for $op {
            fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
                $crate::infer::tract_ops::image_facts(inputs, self.image_dims().1)
            }

            as_op!();
        }
    };
}
use image_convolution_op;

/// `fn $name(args) -> ret` that runs `$here(args)` compiled for AVX-512 (F, BW, VL) or AVX2
/// where this CPU has them, else for the baseline; `$here` must be `#[inline(always)]`, so
/// that its loops are compiled into each copy and vectorise 16 or 8 wide instead of baseline
/// x86-64's 4. Only what is inlined gains: a closure handed to rayon, or a function that is
/// not `#[inline(always)]`, is code of its own at the baseline (perf showed a fifth of
/// ETH-XGaze's time in such closures on one Zen 5 thread), hence a copy per function.
macro_rules! simd_copies {
    ($(#[$meta:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? = $here:path;) => {
        $(#[$meta])*
        fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                /// # Safety
                /// The CPU must have AVX-512 F, BW and VL.
                #[target_feature(enable = "avx512f,avx512bw,avx512vl,avx2")]
                unsafe fn avx512($($arg: $ty),*) $(-> $ret)? {
                    $here($($arg),*)
                }
                /// # Safety
                /// The CPU must have AVX2.
                #[target_feature(enable = "avx2")]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $here($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512bw")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                {
                    // Safety: the CPU has the features the copy is compiled for.
                    return unsafe { avx512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // Safety: as above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            $here($($arg),*)
        }
    };
}
use simd_copies;

/// The output fact of [`convolve_images`]: the input's batch, `[c_out, oh, ow]`.
fn image_facts(inputs: &[&TypedFact], [c_out, oh, ow]: [usize; 3]) -> TractResult<TVec<TypedFact>> {
    Ok(tvec!(f32::fact(&[
        inputs[0].shape[0].clone(),
        c_out.into(),
        oh.into(),
        ow.into()
    ])))
}

#[cfg(test)]
mod testing {
    use tract_onnx::prelude::*;

    /// The model's output for `input`: shape and values.
    pub fn run(model: TypedModel, input: &Tensor) -> (Vec<usize>, Vec<f32>) {
        let plan = model.into_optimized().unwrap().into_runnable().unwrap();
        let out = plan.run(tvec!(input.clone().into())).unwrap().remove(0);
        let view = out.to_plain_array_view::<f32>().unwrap();
        (view.shape().to_vec(), view.iter().copied().collect())
    }

    /// `n` values spread over [-1, 1] in steps of 0.001: the weights, biases and images of the
    /// convolution tests.
    pub fn uniform(rng: &mut crate::rng::SplitMix64, n: usize) -> Vec<f32> {
        (0..n).map(|_| rng.below(2001) as f32 / 1000.0 - 1.0).collect()
    }

    /// Each value of `got` within `tolerance` of `expected`'s; `what` names the case.
    pub fn assert_close(got: &[f32], expected: &[f32], tolerance: f32, what: &str) {
        assert_eq!(got.len(), expected.len(), "{what}: lengths");
        for (i, (a, b)) in got.iter().zip(expected).enumerate() {
            assert!((a - b).abs() <= tolerance, "{what}, value {i}: {a} vs {b}");
        }
    }

    /// Random values with ties (a small set of levels), so "which of two equal values" and
    /// negative numbers are both exercised.
    pub fn input(shape: &[usize]) -> Tensor {
        let mut rng = crate::rng::SplitMix64::new(7);
        let len = shape.iter().product();
        let values: Vec<f32> = (0..len).map(|_| (rng.below(9) as f32 - 4.0) * 0.37).collect();
        Tensor::from_shape(shape, &values).unwrap()
    }
}
