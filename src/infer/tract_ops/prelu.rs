//! PReLU as the converter writes it, `Max(x, 0) + alpha * Min(x, 0)`, which tract runs as two
//! element-wise passes.

use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;
use tract_onnx::tract_core::ops::binary::TypedBinOp;
use tract_onnx::tract_core::{args_1, as_op, op_as_typed_op, op_out_of_plan};

/// Replaces every PReLU the converter wrote as `Max(x, 0) + alpha * Min(x, 0)`
/// (`scripts/models/convert_mediapipe.py`, for tract's sake) by one [`PerChannelPrelu`] pass
/// over `x`: tract runs that chain as two element-wise passes, 0.6 ms of the face mesh.
/// Returns how many were replaced.
pub(super) fn swap_prelus(model: &mut TypedModel) -> TractResult<usize> {
    let mut swapped = 0;
    for id in 0..model.nodes.len() {
        let Some((x, prelu)) = prelu_chain(model, &model.nodes[id])? else {
            continue;
        };
        let mut patch = TypedModelPatch::default();
        let tapped = patch.tap_model(model, x)?;
        let wire = patch.wire_node(&model.nodes[id].name, prelu, &[tapped])?[0];
        patch.shunt_outside(model, OutletId::new(id, 0), wire)?;
        patch.apply(model)?;
        swapped += 1;
    }
    Ok(swapped)
}

/// When `add` ends a chain `Max(x, 0) + Mul(Min(x, 0), alpha)` with `alpha` a constant per
/// channel of `x` (or one value): `x` and the op for it.
fn prelu_chain(model: &TypedModel, add: &TypedNode) -> TractResult<Option<(OutletId, PerChannelPrelu)>> {
    if bin_op(add) != Some("Add") {
        return Ok(None);
    }
    let node = |outlet: OutletId| &model.nodes[outlet.node];
    let konst = |outlet: OutletId| model.outlet_fact(outlet).map(|f| f.konst.clone());
    let is_zero = |outlet: OutletId| -> TractResult<bool> {
        Ok(konst(outlet)?.is_some_and(|k| k.is_all_zero().unwrap_or(false)))
    };
    for (pos, scaled) in [(add.inputs[0], add.inputs[1]), (add.inputs[1], add.inputs[0])] {
        let (max, mul) = (node(pos), node(scaled));
        if bin_op(max) != Some("Max") || bin_op(mul) != Some("Mul") || !is_zero(max.inputs[1])? {
            continue;
        }
        let min = node(mul.inputs[0]);
        let x = max.inputs[0];
        if bin_op(min) != Some("Min") || min.inputs[0] != x || !is_zero(min.inputs[1])? {
            continue;
        }
        let Some(alpha) = konst(mul.inputs[1])? else {
            continue;
        };
        let fact = model.outlet_fact(x)?;
        let Some(shape) = fact.shape.as_concrete() else {
            continue;
        };
        if fact.datum_type == f32::datum_type() && alpha.datum_type() == f32::datum_type() {
            if let Some(prelu) = PerChannelPrelu::new(shape, &alpha)? {
                return Ok(Some((x, prelu)));
            }
        }
    }
    Ok(None)
}

/// The element-wise op `node` runs, when it is one.
fn bin_op(node: &TypedNode) -> Option<&'static str> {
    node.op_as::<TypedBinOp>()
        .filter(|op| op.1.is_none())
        .map(|op| op.0.name())
}

/// PReLU with one slope per channel: `x` where `x > 0`, else `alpha[c] * x`, for `x` of a
/// fixed shape whose channel axis has `alpha.len()` values (blocks of `inner` values each).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct PerChannelPrelu {
    alpha: Arc<Tensor>,
    inner: usize,
}

impl PerChannelPrelu {
    /// The op for `x` of `shape`, when `alpha` broadcasts to it along one axis (or is one value).
    fn new(shape: &[usize], alpha: &Arc<Tensor>) -> TractResult<Option<Self>> {
        let rank = shape.len();
        let dims = alpha.shape();
        if dims.len() > rank {
            return Ok(None);
        }
        let padded: Vec<usize> = std::iter::repeat_n(1, rank - dims.len())
            .chain(dims.iter().copied())
            .collect();
        let varying: Vec<usize> = (0..rank).filter(|&a| padded[a] != 1).collect();
        let inner = match varying.as_slice() {
            [] => shape.iter().product(),
            [axis] if padded[*axis] == shape[*axis] => shape[axis + 1..].iter().product(),
            _ => return Ok(None),
        };
        Ok((inner > 0).then(|| Self {
            alpha: alpha.clone(),
            inner,
        }))
    }
}

impl Op for PerChannelPrelu {
    fn name(&self) -> StaticName {
        "PerChannelPrelu".into()
    }

    op_as_typed_op!();
}

impl EvalOp for PerChannelPrelu {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let input = args_1!(inputs);
        let mut output = input.into_tensor();
        let alpha = self.alpha.try_as_plain_ram()?;
        let alpha = alpha.as_slice::<f32>()?;
        apply_slopes(
            output.try_as_plain_ram_mut()?.as_slice_mut::<f32>()?,
            alpha,
            self.inner,
        )?;
        Ok(tvec!(output.into_tvalue()))
    }
}

impl TypedOp for PerChannelPrelu {
    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        Ok(tvec!(inputs[0].without_value()))
    }

    as_op!();
}

/// `values` (channel blocks of `inner` values, `slopes.len()` channels, repeated) through PReLU.
fn apply_slopes(values: &mut [f32], slopes: &[f32], inner: usize) -> TractResult<()> {
    let per_item = inner * slopes.len();
    ensure!(
        values.len().is_multiple_of(per_item),
        "PerChannelPrelu on {} values",
        values.len()
    );
    for channels in values.chunks_exact_mut(per_item) {
        for (block, &slope) in channels.chunks_exact_mut(inner).zip(slopes) {
            // A select, not a branch: the sign of `x` is data, and the select vectorises.
            for v in block {
                let x = *v;
                *v = if x > 0.0 { x } else { x * slope };
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::testing::{input, run};
    use super::*;
    use tract_onnx::tract_core::ops::math;

    /// `Max(x, 0) + Mul(Min(x, 0), alpha)` over an `input` shape, as the converter writes a
    /// PReLU; `min_zero` is the constant the `Min` takes (0 for a real PReLU).
    fn prelu_model(input: &[usize], alpha: Tensor, min_zero: f32) -> TypedModel {
        let mut model = TypedModel::default();
        let x = model.add_source("x", f32::fact(input)).unwrap();
        let ones = vec![1; input.len()];
        let zero = model
            .add_const("zero", Tensor::from_shape(&ones, &[0.0f32]).unwrap())
            .unwrap();
        let other = model
            .add_const("other", Tensor::from_shape(&ones, &[min_zero]).unwrap())
            .unwrap();
        let alpha = model.add_const("alpha", alpha).unwrap();
        let pos = model.wire_node("pos", math::max(), &[x, zero]).unwrap()[0];
        let neg = model.wire_node("neg", math::min(), &[x, other]).unwrap()[0];
        let scaled = model.wire_node("scaled", math::mul(), &[neg, alpha]).unwrap()[0];
        let y = model.wire_node("y", math::add(), &[pos, scaled]).unwrap();
        model.select_output_outlets(&y).unwrap();
        model
    }

    #[test]
    fn swapped_prelus_give_the_same_values() {
        let slopes = [-0.4f32, 0.25, 1.5];
        for alpha in [
            Tensor::from_shape(&[1, 3, 1, 1], &slopes).unwrap(),
            Tensor::from_shape(&[1, 1, 4, 1], &[0.5f32, -1.1, 0.0, 2.0]).unwrap(),
            Tensor::from_shape(&[1, 1, 1, 1], &[0.3f32]).unwrap(),
        ] {
            let shape = [2, 3, 4, 5];
            let x = input(&shape);
            let plain = run(prelu_model(&shape, alpha.clone(), 0.0), &x);
            let mut model = prelu_model(&shape, alpha.clone(), 0.0);
            assert_eq!(swap_prelus(&mut model).unwrap(), 1, "{alpha:?}");
            let swapped = run(model, &x);
            assert_eq!(swapped, plain, "{alpha:?}");
        }
    }

    #[test]
    fn chains_that_are_not_prelus_are_left_alone() {
        let shape = [1, 3, 4, 5];
        let per_channel = Tensor::from_shape(&[1, 3, 1, 1], &[-0.4f32, 0.25, 1.5]).unwrap();
        let mut shifted = prelu_model(&shape, per_channel, 0.5);
        assert_eq!(swap_prelus(&mut shifted).unwrap(), 0);
        let two_axes = Tensor::from_shape(&[1, 3, 4, 1], &[0.5f32; 12]).unwrap();
        let mut model = prelu_model(&shape, two_axes, 0.0);
        assert_eq!(swap_prelus(&mut model).unwrap(), 0);
    }
}
