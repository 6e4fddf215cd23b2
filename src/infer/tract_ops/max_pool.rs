//! Max pooling over the last two axes. tract lowers it to a loop that tests bounds at every
//! tap: the 2×2 stride-2 pools of the MediaPipe networks get [`MaxPool2x2`], others (ResNet's
//! padded 3×3 stride-2 stem pool) [`MaxPoolRows`].

use super::simd_copies;
use tract_linalg::multithread::{current_tract_executor, Executor};
use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;
use tract_onnx::tract_core::ops::cnn::MaxPool;
use tract_onnx::tract_core::{args_1, as_op, op_as_typed_op, op_out_of_plan};

/// Replaces by [`MaxPool2x2`] every 2×2, stride-2 f32 `MaxPool` over the last two axes
/// (channels first) whose sides are even and that has no padding to add. tract lowers such a
/// pool to a loop that tests bounds for every tap, ~2 ns an input value: the face mesh's five
/// pools took 0.6 ms of its 4.8 (docs/PERFORMANCE.md, `bench profile`). Returns how many
/// pools were replaced.
pub(super) fn swap_max_pools(model: &mut TypedModel) -> TractResult<usize> {
    super::swap_each(model, |model, node| {
        Ok(is_plain_2x2(model, node)?.then_some(MaxPool2x2))
    })
}

/// Replaces by [`MaxPoolRows`] every other f32 `MaxPool` over the last two axes whose
/// windows each hold at least one input value: ETH-XGaze's 3×3 stride-2 pool padded by one
/// took tract 1.5 ms of its 15 (`bench profile`). Returns how many pools were replaced.
pub(super) fn swap_row_pools(model: &mut TypedModel) -> TractResult<usize> {
    super::swap_each(model, row_pool)
}

/// The [`MaxPoolRows`] that computes what `node` does, when there is one.
fn row_pool(model: &TypedModel, node: &TypedNode) -> TractResult<Option<MaxPoolRows>> {
    let Some(pool) = node.op_as::<MaxPool>() else {
        return Ok(None);
    };
    let spec = &pool.pool_spec;
    let fact = model.outlet_fact(node.inputs[0])?;
    let Some(shape) = fact.shape.as_concrete() else {
        return Ok(None);
    };
    let rank = shape.len();
    if fact.datum_type != f32::datum_type()
        || pool.with_index_outputs.is_some()
        || rank < 2
        || spec.data_format.shape(shape.to_vec())?.hw_axes() != (rank - 2..rank)
        || spec.kernel_shape.len() != 2
        || spec
            .dilations
            .as_deref()
            .is_some_and(|d| d.iter().any(|&v| v != 1))
    {
        return Ok(None);
    }
    let strides = spec.strides.as_deref().map_or([1, 1], |s| [s[0], s[1]]);
    let dims = spec.computed_padding(&shape[rank - 2..]);
    let kernel = [spec.kernel_shape[0], spec.kernel_shape[1]];
    let op = MaxPoolRows {
        kernel,
        strides,
        pads: [dims[0].pad_before, dims[1].pad_before],
        input: [shape[rank - 2], shape[rank - 1]],
        output: [dims[0].convoluted.to_usize()?, dims[1].convoluted.to_usize()?],
    };
    Ok(op.every_window_holds_a_value().then_some(op))
}

/// Whether `node` is a pool [`MaxPool2x2`] computes the same as.
fn is_plain_2x2(model: &TypedModel, node: &TypedNode) -> TractResult<bool> {
    let Some(pool) = node.op_as::<MaxPool>() else {
        return Ok(false);
    };
    let spec = &pool.pool_spec;
    let fact = model.outlet_fact(node.inputs[0])?;
    let Some(shape) = fact.shape.as_concrete() else {
        return Ok(false);
    };
    let rank = shape.len();
    let geometry = spec.data_format.shape(shape.to_vec())?;
    Ok(fact.datum_type == f32::datum_type()
        && pool.with_index_outputs.is_none()
        && spec.kernel_shape.as_slice() == [2, 2]
        && spec.strides.as_deref().is_some_and(|s| s == [2, 2])
        && spec.dilations.as_deref().is_none_or(|d| d == [1, 1])
        && rank >= 2
        && geometry.hw_axes() == (rank - 2..rank)
        && shape[rank - 2..].iter().all(|&side| side >= 2 && side % 2 == 0)
        // Valid, or a "same" padding that comes to nothing on even sides (BlazeFace's).
        && spec
            .computed_padding(&shape[rank - 2..])
            .iter()
            .all(|d| d.pad_before == 0 && d.pad_after == 0))
}

/// Max pooling, 2×2 windows at stride 2, over the last two axes of an f32 tensor whose last
/// two sides are even: each output row from two whole input rows, no bounds to test.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct MaxPool2x2;

impl Op for MaxPool2x2 {
    fn name(&self) -> StaticName {
        "MaxPool2x2".into()
    }

    op_as_typed_op!();
}

impl EvalOp for MaxPool2x2 {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let input = args_1!(inputs);
        let shape = input.shape();
        let rank = shape.len();
        ensure!(
            rank >= 2 && shape[rank - 2..].iter().all(|&side| side % 2 == 0),
            "MaxPool2x2 on {shape:?}"
        );
        let (height, width) = (shape[rank - 2], shape[rank - 1]);
        pooled(&input, [height / 2, width / 2], |plain, out| {
            pool_rows(plain, out, width)
        })
    }
}

impl TypedOp for MaxPool2x2 {
    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        let mut shape = inputs[0].shape.to_tvec();
        let rank = shape.len();
        ensure!(rank >= 2, "MaxPool2x2 wants at least two axes");
        for side in &mut shape[rank - 2..] {
            *side = side.clone() / 2;
        }
        Ok(tvec!(inputs[0].datum_type.fact(shape)))
    }

    as_op!();
}

/// The f32 `input` pooled by `pool` (input values, output values) into a tensor whose last
/// two sides are `sides`.
fn pooled(
    input: &TValue,
    sides: [usize; 2],
    pool: impl FnOnce(&[f32], &mut [f32]),
) -> TractResult<TVec<TValue>> {
    let mut shape = input.shape().to_vec();
    let rank = shape.len();
    shape[rank - 2..].copy_from_slice(&sides);
    let mut output = Tensor::zero::<f32>(&shape)?;
    let plain = input.try_as_plain_ram()?;
    pool(
        plain.as_slice::<f32>()?,
        output.try_as_plain_ram_mut()?.as_slice_mut::<f32>()?,
    );
    Ok(tvec!(output.into_tvalue()))
}

/// `pooled[r][x]` = the largest of `input[2r][2x]`, `input[2r][2x+1]`, `input[2r+1][2x]` and
/// `input[2r+1][2x+1]`, over rows of `width` (the planes follow each other, so the row pairs
/// of every plane are consecutive too).
fn pool_rows(input: &[f32], pooled: &mut [f32], width: usize) {
    let larger = |a: f32, b: f32| if b > a { b } else { a };
    for (out, rows) in pooled
        .chunks_exact_mut(width / 2)
        .zip(input.chunks_exact(2 * width))
    {
        let (top, bottom) = rows.split_at(width);
        for ((value, t), b) in out
            .iter_mut()
            .zip(top.chunks_exact(2))
            .zip(bottom.chunks_exact(2))
        {
            *value = larger(larger(t[0], t[1]), larger(b[0], b[1]));
        }
    }
}

/// Max pooling with any window, stride and padding (padding never wins) over the last two
/// axes of an f32 tensor: each output row's window rows folded into one row first, then each
/// output value the largest of its window's columns in that row.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub(super) struct MaxPoolRows {
    kernel: [usize; 2],
    strides: [usize; 2],
    /// Padding before each axis (after it is implied by `output`).
    pads: [usize; 2],
    input: [usize; 2],
    output: [usize; 2],
}

impl MaxPoolRows {
    /// The input range window `o` of an axis covers.
    fn window(&self, axis: usize, o: usize) -> std::ops::Range<usize> {
        let start = (o * self.strides[axis]).saturating_sub(self.pads[axis]);
        let end = (o * self.strides[axis] + self.kernel[axis]).saturating_sub(self.pads[axis]);
        start..end.min(self.input[axis])
    }

    fn every_window_holds_a_value(&self) -> bool {
        self.strides.iter().all(|&s| s > 0)
            && (0..2).all(|axis| (0..self.output[axis]).all(|o| !self.window(axis, o).is_empty()))
    }

    /// The folded row's length: the input row between its padding, room for the last window.
    fn folded_len(&self) -> usize {
        (self.output[1] - 1) * self.strides[1] + self.kernel[1]
    }

    /// One plane. `folded` holds a window's rows folded into one, between padding at -∞ (which
    /// never wins: every window holds a value), so every column window is `kernel` taps long.
    #[inline(always)]
    fn pool_plane(&self, plane: &[f32], pooled: &mut [f32], folded: &mut [f32]) {
        let larger = |a: f32, b: f32| if b > a { b } else { a };
        let width = self.input[1];
        let [_, kw] = self.kernel;
        let [_, sx] = self.strides;
        folded.fill(f32::NEG_INFINITY);
        let inner = self.pads[1]..self.pads[1] + width.min(self.folded_len() - self.pads[1]);
        for (oy, out_row) in pooled.chunks_exact_mut(self.output[1]).enumerate() {
            let rows = self.window(0, oy);
            let inner = &mut folded[inner.clone()];
            inner.copy_from_slice(&plane[rows.start * width..][..inner.len()]);
            for y in rows.start + 1..rows.end {
                for (f, &v) in inner.iter_mut().zip(&plane[y * width..][..width]) {
                    *f = larger(*f, v);
                }
            }
            if (kw, sx) == (3, 2) {
                // ResNet's stem: each output the larger of a pair and the next pair's first, in
                // passes over pairs that vectorise (the general fold below stays scalar).
                let ow = out_row.len();
                for (out, pair) in out_row.iter_mut().zip(folded[..2 * ow].chunks_exact(2)) {
                    *out = larger(pair[0], pair[1]);
                }
                for (out, pair) in out_row.iter_mut().zip(folded[2..].chunks_exact(2)) {
                    *out = larger(*out, pair[0]);
                }
                out_row[ow - 1] = larger(out_row[ow - 1], folded[2 * ow]);
                continue;
            }
            for (ox, out) in out_row.iter_mut().enumerate() {
                let taps = &folded[ox * sx..][..kw];
                *out = taps[1..].iter().fold(taps[0], |m, &v| larger(m, v));
            }
        }
    }
}

simd_copies!(
    /// [`MaxPoolRows::pool_plane`] for this CPU's SIMD (it runs in a closure of its own).
    fn pool_plane(op: &MaxPoolRows, plane: &[f32], pooled: &mut [f32], folded: &mut [f32]) = MaxPoolRows::pool_plane;
);

impl Op for MaxPoolRows {
    fn name(&self) -> StaticName {
        "MaxPoolRows".into()
    }

    op_as_typed_op!();
}

impl EvalOp for MaxPoolRows {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let input = args_1!(inputs);
        let shape = input.shape();
        let rank = shape.len();
        ensure!(
            rank >= 2 && shape[rank - 2..] == self.input,
            "MaxPoolRows on {shape:?}, built for {:?}",
            self.input
        );
        let (plane_in, [out_h, out_w]) = (self.input[0] * self.input[1], self.output);
        let pool_planes = |plain: &[f32], out: &mut [f32], folded: &mut Vec<f32>| {
            let planes = plain.chunks_exact(plane_in);
            for (plane, pooled) in planes.zip(out.chunks_exact_mut(out_h * out_w)) {
                pool_plane(self, plane, pooled, folded);
            }
        };
        // Both halves' rows here, on the calling thread: a worker of the loop that steals a
        // half charges what it allocates to us (`tests/lent_pool_alloc.rs` caught it).
        let [mut folded_a, mut folded_b] = [(); 2].map(|_| vec![0f32; self.folded_len()]);
        // The planes in two halves side by side where the network runs on a pool (ETH-XGaze's
        // stem, 0.8 ms on one thread).
        let pool = match current_tract_executor() {
            Executor::MultiThread(pool) if pool.current_num_threads() > 1 => Some(pool),
            _ => None,
        };
        pooled(&input, self.output, |plain, out| match pool {
            Some(pool) => {
                let half = plain.len() / plane_in / 2;
                let (plain_a, plain_b) = plain.split_at(half * plane_in);
                let (out_a, out_b) = out.split_at_mut(half * out_h * out_w);
                pool.install(|| {
                    rayon::join(
                        || pool_planes(plain_a, out_a, &mut folded_a),
                        || pool_planes(plain_b, out_b, &mut folded_b),
                    )
                });
            }
            None => pool_planes(plain, out, &mut folded_a),
        })
    }
}

impl TypedOp for MaxPoolRows {
    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        let mut shape = inputs[0].shape.to_tvec();
        let rank = shape.len();
        ensure!(rank >= 2, "MaxPoolRows wants at least two axes");
        shape[rank - 2] = self.output[0].into();
        shape[rank - 1] = self.output[1].into();
        Ok(tvec!(inputs[0].datum_type.fact(shape)))
    }

    as_op!();
}

#[cfg(test)]
mod tests {
    use super::super::testing::{input, run};
    use super::*;
    use tract_onnx::tract_core::ops::cnn::{PaddingSpec, PoolSpec};
    use tract_onnx::tract_core::ops::nn::DataFormat;

    /// One `MaxPool` over an `input` shape, as a typed model.
    fn pool_model(
        format: DataFormat,
        input: &[usize],
        kernel: usize,
        stride: usize,
        padding: PaddingSpec,
    ) -> TypedModel {
        let mut model = TypedModel::default();
        let source = model.add_source("x", f32::fact(input)).unwrap();
        let channels = input[format.shape(input.to_vec()).unwrap().c_axis()];
        let spec = PoolSpec {
            data_format: format,
            kernel_shape: tvec!(kernel, kernel),
            padding,
            dilations: None,
            strides: Some(tvec!(stride, stride)),
            input_channels: channels,
            output_channels: channels,
        };
        let pooled = model
            .wire_node("pool", MaxPool::new(spec, None), &[source])
            .unwrap();
        model.select_output_outlets(&pooled).unwrap();
        model
    }

    #[test]
    fn rewritten_pools_give_the_same_values() {
        for (shape, padding) in [
            ([1, 3, 8, 6], PaddingSpec::Valid),
            ([2, 2, 4, 10], PaddingSpec::Valid),
            ([1, 4, 6, 8], PaddingSpec::SameUpper),
        ] {
            let what = format!("{shape:?} {padding:?}");
            let x = input(&shape);
            let plain = run(pool_model(DataFormat::NCHW, &shape, 2, 2, padding.clone()), &x);
            let mut model = pool_model(DataFormat::NCHW, &shape, 2, 2, padding);
            assert_eq!(swap_max_pools(&mut model).unwrap(), 1, "{what}");
            let live_pools = model
                .nodes
                .iter()
                .filter(|n| n.op_as::<MaxPool>().is_some() && !n.outputs[0].successors.is_empty());
            assert_eq!(live_pools.count(), 0);
            let rewritten = run(model, &x);
            assert_eq!(rewritten, plain, "{what}");
        }
    }

    /// Padded, unpadded, odd and strided pools: the same values as tract's own, on one thread
    /// and with the planes in two halves on a pool of two (odd plane counts included).
    #[test]
    fn row_pools_give_the_same_values() {
        use tract_linalg::multithread::multithread_tract_scope;
        let two = Arc::new(rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap());
        let padded = |b, a| PaddingSpec::Explicit(tvec!(b, b), tvec!(a, a));
        for (shape, kernel, stride, padding) in [
            ([1, 3, 9, 8], 3, 2, padded(1, 1)),
            ([2, 2, 8, 7], 3, 2, padded(1, 0)),
            ([1, 2, 7, 7], 3, 1, PaddingSpec::Valid),
            ([1, 2, 6, 10], 2, 2, padded(1, 1)),
            ([1, 4, 6, 8], 3, 2, PaddingSpec::SameUpper),
        ] {
            let what = format!("{shape:?} k{kernel} s{stride} {padding:?}");
            let x = input(&shape);
            let plain = run(
                pool_model(DataFormat::NCHW, &shape, kernel, stride, padding.clone()),
                &x,
            );
            let mut model = pool_model(DataFormat::NCHW, &shape, kernel, stride, padding);
            assert_eq!(swap_row_pools(&mut model).unwrap(), 1, "{what}");
            let split =
                multithread_tract_scope(Executor::MultiThread(two.clone()), || run(model.clone(), &x));
            assert_eq!(run(model, &x), plain, "{what}");
            assert_eq!(split, plain, "{what} on two threads");
        }
        let mut channels_last = pool_model(DataFormat::NHWC, &[1, 8, 6, 3], 3, 2, padded(1, 1));
        assert_eq!(swap_row_pools(&mut channels_last).unwrap(), 0);
        let mut only_padding = pool_model(DataFormat::NCHW, &[1, 1, 4, 4], 2, 2, padded(2, 2));
        assert_eq!(
            swap_row_pools(&mut only_padding).unwrap(),
            0,
            "windows of padding alone"
        );
    }

    #[test]
    fn other_pools_are_left_alone() {
        let padded = PaddingSpec::Explicit(tvec!(0, 0), tvec!(1, 1));
        for (format, shape, kernel, stride, padding) in [
            (DataFormat::NCHW, [1, 3, 7, 6], 2, 2, PaddingSpec::Valid),
            (DataFormat::NCHW, [1, 3, 8, 6], 3, 2, PaddingSpec::Valid),
            (DataFormat::NCHW, [1, 3, 8, 6], 2, 1, PaddingSpec::Valid),
            (DataFormat::NCHW, [1, 3, 8, 6], 2, 2, padded),
            (DataFormat::NHWC, [1, 8, 6, 3], 2, 2, PaddingSpec::Valid),
        ] {
            let what = format!("{format:?} {shape:?} k{kernel} s{stride} {padding:?}");
            let mut model = pool_model(format, &shape, kernel, stride, padding);
            assert_eq!(swap_max_pools(&mut model).unwrap(), 0, "{what}");
        }
    }
}
