//! 2×2 stride-2 max pooling. tract lowers it to a loop that tests bounds at every tap.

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
    let mut swapped = 0;
    for id in 0..model.nodes.len() {
        let node = &model.nodes[id];
        if !is_plain_2x2(model, node)? {
            continue;
        }
        let patch = TypedModelPatch::replace_single_op(model, node, &node.inputs, MaxPool2x2)?;
        patch.apply(model)?;
        swapped += 1;
    }
    Ok(swapped)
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
        let mut pooled_shape = shape.to_vec();
        pooled_shape[rank - 2] /= 2;
        pooled_shape[rank - 1] /= 2;
        let mut output = Tensor::zero::<f32>(&pooled_shape)?;
        let plain = input.try_as_plain_ram()?;
        pool_rows(
            plain.as_slice::<f32>()?,
            output.try_as_plain_ram_mut()?.as_slice_mut::<f32>()?,
            shape[rank - 1],
        );
        Ok(tvec!(output.into_tvalue()))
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
