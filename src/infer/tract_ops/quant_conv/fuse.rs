//! Finds onnxruntime's dynamic-int8 convolution chains in an ONNX graph and puts one
//! `NicoQuantConv` node in each one's place, then gives tract the op that runs that node.

use super::{gemm::Kernel, Geometry, QuantConv};
use std::collections::{HashMap, HashSet};
use tract_onnx::model::{Onnx, ParsingContext};
use tract_onnx::pb::{attribute_proto::AttributeType, AttributeProto, GraphProto, NodeProto, TensorProto};
use tract_onnx::tract_hir::internal::*;

/// The op type of the fused node; not an ONNX op, so only a model rewritten here has it.
const FUSED: &str = "NicoQuantConv";

/// Replaces every `DynamicQuantizeLinear → [Pad] → ConvInteger → Cast → Mul → Add` chain of
/// `graph` whose parts feed nothing else by one fused node. A `DynamicQuantizeLinear` (and its
/// scale product) stays while anything else reads it. Returns how many chains were fused.
pub fn fuse_dynamic_int8(graph: &mut GraphProto) -> usize {
    let chains: Vec<Chain> = {
        let view = GraphView::new(graph);
        graph
            .node
            .iter()
            .enumerate()
            .filter(|(_, n)| n.op_type == "ConvInteger")
            .filter_map(|(i, _)| view.chain(i))
            .collect()
    };
    if chains.is_empty() {
        return 0;
    }
    let removed: HashSet<usize> = chains.iter().flat_map(|c| c.removed.iter().copied()).collect();
    let mut fused: HashMap<usize, NodeProto> = chains.iter().map(|c| (c.at, c.node.clone())).collect();
    let nodes = std::mem::take(&mut graph.node);
    for (i, node) in nodes.into_iter().enumerate() {
        if let Some(f) = fused.remove(&i) {
            graph.node.push(f);
        } else if !removed.contains(&i) {
            graph.node.push(node);
        }
    }
    drop_unread(graph, &["DynamicQuantizeLinear", "Mul", "Reshape"]);
    chains.len()
}

/// Removes nodes of `kinds` none of whose outputs is read by a node or the graph, until none is left.
fn drop_unread(graph: &mut GraphProto, kinds: &[&str]) {
    loop {
        let read: HashSet<&str> = graph
            .node
            .iter()
            .flat_map(|n| n.input.iter())
            .chain(graph.output.iter().map(|o| &o.name))
            .map(String::as_str)
            .collect();
        let unread: Vec<usize> = (0..graph.node.len())
            .filter(|&i| {
                let n = &graph.node[i];
                kinds.contains(&n.op_type.as_str()) && n.output.iter().all(|o| !read.contains(o.as_str()))
            })
            .collect();
        if unread.is_empty() {
            return;
        }
        for i in unread.into_iter().rev() {
            graph.node.remove(i);
        }
    }
}

struct Chain {
    /// Where the fused node goes (the `ConvInteger`'s place: everything it reads comes before).
    at: usize,
    removed: Vec<usize>,
    node: NodeProto,
}

struct GraphView<'a> {
    nodes: &'a [NodeProto],
    producer: HashMap<&'a str, usize>,
    readers: HashMap<&'a str, Vec<usize>>,
    graph_outputs: HashSet<&'a str>,
    initializers: HashMap<&'a str, &'a TensorProto>,
}

impl<'a> GraphView<'a> {
    fn new(graph: &'a GraphProto) -> Self {
        let mut producer = HashMap::new();
        let mut readers: HashMap<&str, Vec<usize>> = HashMap::new();
        for (i, n) in graph.node.iter().enumerate() {
            for o in &n.output {
                producer.insert(o.as_str(), i);
            }
            for input in &n.input {
                readers.entry(input.as_str()).or_default().push(i);
            }
        }
        Self {
            nodes: &graph.node,
            producer,
            readers,
            graph_outputs: graph.output.iter().map(|o| o.name.as_str()).collect(),
            initializers: graph.initializer.iter().map(|t| (t.name.as_str(), t)).collect(),
        }
    }

    /// The node producing `value`, when it is an `op`.
    fn made_by(&self, value: &str, op: &str) -> Option<usize> {
        self.producer
            .get(value)
            .copied()
            .filter(|&i| self.nodes[i].op_type == op)
    }

    /// The one node reading `value` (and not a graph output), when it is an `op`.
    fn only_reader(&self, value: &str, op: &str) -> Option<usize> {
        match self.readers.get(value).map(Vec::as_slice) {
            Some(&[i]) if self.nodes[i].op_type == op && !self.graph_outputs.contains(value) => Some(i),
            _ => None,
        }
    }

    fn is_initializer(&self, value: &str) -> bool {
        self.initializers.contains_key(value)
    }

    fn chain(&self, conv_at: usize) -> Option<Chain> {
        let conv = &self.nodes[conv_at];
        let ints = |name: &str| attr(conv, name).map(|a| a.ints.clone());
        if conv.input.len() != 4
            || !self.is_initializer(&conv.input[1])
            || !self.is_initializer(&conv.input[3])
            || attr(conv, "group").is_some_and(|a| a.i != 1)
            || ints("dilations").is_some_and(|d| d.iter().any(|&v| v != 1))
            || ints("pads").is_some_and(|p| p.iter().any(|&v| v != 0))
            || attr(conv, "auto_pad").is_some_and(|a| !a.s.is_empty() && a.s != b"NOTSET")
        {
            return None;
        }
        let kernel = ints("kernel_shape")?;
        let strides = ints("strides").unwrap_or_else(|| vec![1, 1]);
        let mut removed = vec![conv_at];
        let (quantised, pads) = match self.made_by(&conv.input[0], "Pad") {
            Some(pad_at) => {
                let pad = &self.nodes[pad_at];
                let constant = attr(pad, "mode").is_none_or(|a| a.s == b"constant");
                if !constant
                    || pad.input.len() != 3
                    || pad.input[2] != conv.input[2]
                    || self.only_reader(&pad.output[0], "ConvInteger") != Some(conv_at)
                {
                    return None;
                }
                let pads = int64s(self.initializers.get(pad.input[1].as_str())?)?;
                // [n, c, top, left] begins then ends: only the spatial axes may be padded.
                let [0, 0, top, left, 0, 0, bottom, right] = pads[..] else {
                    return None;
                };
                removed.push(pad_at);
                (&pad.input[0], [top, left, bottom, right])
            }
            None => (&conv.input[0], [0; 4]),
        };
        let dql = &self.nodes[self.made_by(quantised, "DynamicQuantizeLinear")?];
        if dql.output.len() != 3 || dql.output[0] != *quantised || dql.output[2] != conv.input[2] {
            return None;
        }
        let cast_at = self.only_reader(&conv.output[0], "Cast")?;
        let cast = &self.nodes[cast_at];
        if attr(cast, "to").map(|a| a.i) != Some(1) {
            return None;
        }
        let mul_at = self.only_reader(&cast.output[0], "Mul")?;
        let mul = &self.nodes[mul_at];
        let scales = other(mul, &cast.output[0])?;
        let scales = &self.nodes[self.made_by(scales, "Mul")?];
        let weight_scale = other(scales, &dql.output[1]).filter(|s| self.is_initializer(s))?;
        let add_at = self.only_reader(&mul.output[0], "Add")?;
        let add = &self.nodes[add_at];
        let bias = other(add, &mul.output[0])?;
        let bias = match self.made_by(bias, "Reshape") {
            Some(r) => &self.nodes[r].input[0],
            None => bias,
        };
        if !self.is_initializer(bias) {
            return None;
        }
        removed.extend([cast_at, mul_at, add_at]);
        let all: Vec<i64> = pads.iter().chain(&kernel).chain(&strides).copied().collect();
        if kernel.len() != 2 || strides.len() != 2 || all.iter().any(|&v| !(0..=4096).contains(&v)) {
            return None;
        }
        let node = NodeProto {
            name: format!("{}.fused", conv.name),
            op_type: FUSED.into(),
            input: vec![
                dql.input[0].clone(),
                conv.input[1].clone(),
                weight_scale.clone(),
                conv.input[3].clone(),
                bias.clone(),
            ],
            output: vec![add.output[0].clone()],
            attribute: vec![
                ints_attr("kernel_shape", &kernel),
                ints_attr("strides", &strides),
                ints_attr("pads", &pads),
            ],
            ..NodeProto::default()
        };
        Some(Chain {
            at: conv_at,
            removed,
            node,
        })
    }
}

fn attr<'n>(node: &'n NodeProto, name: &str) -> Option<&'n AttributeProto> {
    node.attribute.iter().find(|a| a.name == name)
}

/// The input of a two-input `node` that is not `one`.
fn other<'n>(node: &'n NodeProto, one: &str) -> Option<&'n String> {
    match node.input.as_slice() {
        [a, b] if a == one => Some(b),
        [a, b] if b == one => Some(a),
        _ => None,
    }
}

fn int64s(t: &TensorProto) -> Option<Vec<i64>> {
    const INT64: i32 = 7;
    if t.data_type != INT64 {
        return None;
    }
    if !t.int64_data.is_empty() {
        return Some(t.int64_data.clone());
    }
    let bytes = t.raw_data.chunks_exact(8);
    bytes
        .remainder()
        .is_empty()
        .then(|| bytes.map(|b| i64::from_le_bytes(b.try_into().unwrap())).collect())
}

fn ints_attr(name: &str, values: &[i64]) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: AttributeType::Ints as i32,
        ints: values.to_vec(),
        ..AttributeProto::default()
    }
}

/// Lets `onnx` load the fused nodes.
pub fn register(onnx: &mut Onnx) {
    onnx.op_register.insert(FUSED, load_fused);
}

fn load_fused(_ctx: &ParsingContext, node: &NodeProto) -> TractResult<(Box<dyn InferenceOp>, Vec<String>)> {
    let two = |name: &str| -> TractResult<[usize; 2]> {
        let v: Vec<usize> = node.get_attr_vec(name)?;
        v.try_into().map_err(|v| format_err!("{FUSED} {name} {v:?}"))
    };
    let pads: Vec<usize> = node.get_attr_vec("pads")?;
    let pads = pads.try_into().map_err(|v| format_err!("{FUSED} pads {v:?}"))?;
    Ok((
        expand(FusedConv {
            kernel: two("kernel_shape")?,
            strides: two("strides")?,
            pads,
        }),
        vec![],
    ))
}

/// The fused node before tract knows its input's shape.
#[derive(Debug, Clone)]
struct FusedConv {
    kernel: [usize; 2],
    strides: [usize; 2],
    pads: [usize; 4],
}

impl FusedConv {
    fn geometry(&self, c_in: usize, h: usize, w: usize) -> Geometry {
        Geometry {
            c_in,
            h,
            w,
            kernel: self.kernel,
            strides: self.strides,
            pads: self.pads,
        }
    }
}

impl Expansion for FusedConv {
    fn name(&self) -> StaticName {
        FUSED.into()
    }

    fn rules<'r, 'p: 'r, 's: 'r>(
        &'s self,
        s: &mut Solver<'r>,
        inputs: &'p [TensorProxy],
        outputs: &'p [TensorProxy],
    ) -> InferenceResult {
        check_input_arity(inputs, 5)?;
        check_output_arity(outputs, 1)?;
        s.equals(&inputs[0].datum_type, f32::datum_type())?;
        s.equals(&outputs[0].datum_type, f32::datum_type())?;
        s.equals(&inputs[0].rank, 4)?;
        s.equals(&outputs[0].rank, 4)?;
        s.equals(&outputs[0].shape[0], &inputs[0].shape[0])?;
        s.equals(&outputs[0].shape[1], &inputs[1].shape[0])?;
        s.given(&inputs[0].shape, move |s, shape| {
            let (Ok(h), Ok(w)) = (shape[2].to_usize(), shape[3].to_usize()) else {
                return Ok(());
            };
            let Some([oh, ow]) = self.geometry(0, h, w).output() else {
                bail!(
                    "{FUSED}: kernel {:?} over {h}×{w} padded {:?}",
                    self.kernel,
                    self.pads
                );
            };
            s.equals(&outputs[0].shape[2], oh.to_dim())?;
            s.equals(&outputs[0].shape[3], ow.to_dim())
        })
    }

    fn wire(&self, prefix: &str, model: &mut TypedModel, inputs: &[OutletId]) -> TractResult<TVec<OutletId>> {
        let shape = model
            .outlet_fact(inputs[0])?
            .shape
            .as_concrete()
            .map(|s| s.to_vec());
        let Some([_, c_in, h, w]) = shape.as_deref().and_then(|s| <[usize; 4]>::try_from(s).ok()) else {
            bail!("{FUSED} {prefix} wants an input of fixed shape [n, c, h, w], not {shape:?}");
        };
        let konst = |i: usize| -> TractResult<Arc<Tensor>> {
            model
                .outlet_fact(inputs[i])?
                .konst
                .clone()
                .with_context(|| format!("{FUSED} {prefix}: input {i} is not a constant"))
        };
        let (weights, scale, zero, bias) = (konst(1)?, konst(2)?, konst(3)?, konst(4)?);
        let weights = weights.try_as_plain_ram()?;
        let (scale, zero, bias) = (
            scale.try_as_plain_ram()?,
            zero.try_as_plain_ram()?,
            bias.try_as_plain_ram()?,
        );
        let weights = weights.as_slice::<u8>()?;
        let (scale, zero, bias) = (
            scale.as_slice::<f32>()?,
            zero.as_slice::<u8>()?,
            bias.as_slice::<f32>()?,
        );
        let ([scale], [zero]) = (scale, zero) else {
            bail!("{FUSED} {prefix}: one weight scale and zero point expected");
        };
        let op = QuantConv::new(
            self.geometry(c_in, h, w),
            weights,
            *zero,
            *scale,
            bias,
            Kernel::best(),
        )
        .with_context(|| format!("{FUSED} {prefix}: weights, bias and shape disagree"))?;
        model.wire_node(prefix, op, &[inputs[0]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(op: &str, inputs: &[&str], outputs: &[&str], attribute: Vec<AttributeProto>) -> NodeProto {
        NodeProto {
            op_type: op.into(),
            name: format!("{op}:{}", outputs[0]),
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: outputs.iter().map(|s| s.to_string()).collect(),
            attribute,
            ..NodeProto::default()
        }
    }

    fn initializer(name: &str, data_type: i32, raw_data: Vec<u8>) -> TensorProto {
        TensorProto {
            name: name.into(),
            data_type,
            raw_data,
            ..TensorProto::default()
        }
    }

    /// One chain as the quantiser writes it, with `extra` appended (e.g. another reader).
    fn graph(extra: Vec<NodeProto>) -> GraphProto {
        let pads: Vec<u8> = [0i64, 0, 1, 1, 0, 0, 1, 1]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let mut nodes = vec![
            node("DynamicQuantizeLinear", &["x"], &["xq", "xs", "xz"], vec![]),
            node("Mul", &["xs", "ws"], &["s"], vec![]),
            node("Pad", &["xq", "pads", "xz"], &["xp"], vec![]),
            node(
                "ConvInteger",
                &["xp", "w", "xz", "wz"],
                &["acc"],
                vec![ints_attr("kernel_shape", &[3, 3])],
            ),
            node(
                "Cast",
                &["acc"],
                &["accf"],
                vec![AttributeProto {
                    name: "to".into(),
                    i: 1,
                    ..AttributeProto::default()
                }],
            ),
            node("Mul", &["accf", "s"], &["y0"], vec![]),
            node("Reshape", &["b", "bshape"], &["br"], vec![]),
            node("Add", &["y0", "br"], &["y"], vec![]),
            node("Relu", &["y"], &["out"], vec![]),
        ];
        nodes.extend(extra);
        GraphProto {
            node: nodes,
            initializer: vec![
                initializer("pads", 7, pads),
                initializer("w", 2, vec![0; 9]),
                initializer("wz", 2, vec![128]),
                initializer("ws", 1, vec![0; 4]),
                initializer("b", 1, vec![0; 4]),
                initializer("bshape", 7, vec![0; 8]),
            ],
            ..GraphProto::default()
        }
    }

    #[test]
    fn a_chain_becomes_one_node_reading_the_float_input() {
        let mut g = graph(vec![]);
        assert_eq!(fuse_dynamic_int8(&mut g), 1);
        let ops: Vec<&str> = g.node.iter().map(|n| n.op_type.as_str()).collect();
        assert_eq!(ops, [FUSED, "Relu"], "the quantiser's nodes are gone");
        let fused = &g.node[0];
        assert_eq!(fused.input, ["x", "w", "ws", "wz", "b"]);
        assert_eq!(fused.output, ["y"]);
        let pads = fused.attribute.iter().find(|a| a.name == "pads").unwrap();
        assert_eq!(pads.ints, [1, 1, 1, 1]);
    }

    /// A part read by anything else, a grouped convolution or padding of the channels stays
    /// as it is (tract then refuses the graph, as before).
    #[test]
    fn chains_that_are_not_the_pattern_are_left_alone() {
        let mut read_elsewhere = graph(vec![node("Relu", &["accf"], &["other"], vec![])]);
        assert_eq!(fuse_dynamic_int8(&mut read_elsewhere), 0);
        let mut grouped = graph(vec![]);
        grouped.node[3].attribute.push(AttributeProto {
            name: "group".into(),
            i: 2,
            ..AttributeProto::default()
        });
        assert_eq!(fuse_dynamic_int8(&mut grouped), 0);
        let mut channels_padded = graph(vec![]);
        channels_padded.initializer[0] = initializer(
            "pads",
            7,
            [0i64, 1, 1, 1, 0, 0, 1, 1]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect(),
        );
        assert_eq!(fuse_dynamic_int8(&mut channels_padded), 0);
        assert_eq!(channels_padded.node.len(), 9);
    }

    /// A quantised input read by two convolutions (a block's first conv and its downsample)
    /// keeps its `DynamicQuantizeLinear` until both are fused.
    #[test]
    fn a_shared_quantisation_stays_while_anything_reads_it() {
        let mut g = graph(vec![node("Identity", &["xq"], &["kept"], vec![])]);
        assert_eq!(fuse_dynamic_int8(&mut g), 1);
        assert!(g.node.iter().any(|n| n.op_type == "DynamicQuantizeLinear"));
    }
}
