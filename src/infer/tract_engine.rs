//! A network on tract: the spec's input shapes fixed, decluttered, our faster ops swapped in
//! (`tract_ops`), optimised, one state reused per run.
//! tract takes its inputs by value and allocates inside every run (docs/PERFORMANCE.md).

use super::{spec::ModelSpec, InferError};
use crate::alloc_count::{self, in_scope, Scope};
use std::sync::Arc;
use tract_linalg::multithread::{multithread_tract_scope, Executor};
use tract_onnx::prelude::*;

pub struct TractNet {
    plan: Arc<TypedSimplePlan>,
    state: TypedSimpleState,
    inputs: Vec<Tensor>,
    /// What the matrix products run on: the calling thread, or a pool ([`pool`]).
    executor: Executor,
}

fn tract_error(model: &str, e: impl std::fmt::Display) -> InferError {
    InferError::Engine {
        engine: "tract",
        model: model.to_owned(),
        message: format!("{e:#}"),
    }
}

/// A pool of `threads` for tract's `multithread-mm`, its threads charged to [`Scope::Engine`].
pub fn pool(threads: usize, model: &str) -> Result<Arc<rayon::ThreadPool>, InferError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("nico-gaze-tract-{i}"))
        .start_handler(|_| alloc_count::set_thread_scope(Scope::Engine))
        .build()
        .map(Arc::new)
        .map_err(|e| tract_error(model, format!("cannot start {threads} threads: {e}")))
}

impl TractNet {
    /// Parses `bytes`, checks the input and output names and shapes against `spec`, and plans it.
    pub fn load(spec: &ModelSpec, bytes: &[u8]) -> Result<Self, InferError> {
        let name = &spec.name;
        let mismatch = |what: String| InferError::Mismatch {
            model: name.clone(),
            what,
        };
        let mut onnx = tract_onnx::onnx();
        super::tract_ops::register(&mut onnx);
        let mut proto = onnx
            .proto_model_for_read(&mut &bytes[..])
            .map_err(|e| tract_error(name, e))?;
        let fused = proto
            .graph
            .as_mut()
            .map_or(0, super::tract_ops::fuse_dynamic_int8);
        tracing::debug!(model = %name, fused, "dynamic int8 convolutions fused");
        let mut model = onnx
            .model_for_proto_model(&proto)
            .map_err(|e| tract_error(name, e))?;
        let declared: Vec<_> = spec.inputs().collect();
        if model.inputs.len() != declared.len() {
            return Err(mismatch(format!(
                "it has {} inputs, the spec declares {}",
                model.inputs.len(),
                declared.len()
            )));
        }
        for (i, input) in declared.iter().enumerate() {
            let node = &model.node(model.inputs[i].node).name;
            if *node != input.name {
                return Err(mismatch(format!(
                    "input {i} is named `{node}`, the spec says `{}`",
                    input.name
                )));
            }
            model
                .set_input_fact(i, f32::fact(&input.shape).into())
                .map_err(|e| tract_error(name, e))?;
        }
        let mut typed = model
            .into_typed()
            .map_err(|e| mismatch(format!("the spec's input shapes do not fit: {e}")))?;
        let pointwise =
            super::tract_ops::swap_before_declutter(&mut typed).map_err(|e| tract_error(name, e))?;
        let mut typed = typed
            .into_decluttered()
            .map_err(|e| mismatch(format!("the spec's input shapes do not fit: {e}")))?;
        let swapped = super::tract_ops::swap_ours(&mut typed).map_err(|e| tract_error(name, e))?;
        tracing::debug!(model = %name, pointwise, ?swapped, "tract ops swapped for ours");
        let typed = typed.into_optimized().map_err(|e| tract_error(name, e))?;
        if typed.outputs.len() != spec.outputs.len() {
            return Err(mismatch(format!(
                "it has {} outputs, the spec declares {}",
                typed.outputs.len(),
                spec.outputs.len()
            )));
        }
        for (i, output) in spec.outputs.iter().enumerate() {
            let fact = typed.output_fact(i).map_err(|e| tract_error(name, e))?;
            let shape: Option<Vec<usize>> = fact.shape.as_concrete().map(|s| s.to_vec());
            if shape.as_deref() != Some(output.shape.as_slice()) {
                return Err(mismatch(format!(
                    "output {i} has shape {:?}, the spec says {:?}",
                    fact.shape, output.shape
                )));
            }
            let node_name = &typed.node(typed.outputs[i].node).name;
            if *node_name != output.name && !typed.outlet_labels.values().any(|l| *l == output.name) {
                return Err(mismatch(format!(
                    "output {i} is named `{node_name}`, the spec says `{}`",
                    output.name
                )));
            }
        }
        let plan = typed.into_runnable().map_err(|e| tract_error(name, e))?;
        let state = TypedSimpleState::new(&plan).map_err(|e| tract_error(name, e))?;
        let inputs = declared
            .iter()
            .map(|t| Tensor::zero::<f32>(&t.shape))
            .collect::<Result<_, _>>()
            .map_err(|e| tract_error(name, e))?;
        Ok(Self {
            plan,
            state,
            inputs,
            executor: Executor::SingleThread,
        })
    }

    pub fn input(&self, i: usize) -> &[f32] {
        self.inputs[i]
            .to_plain_array_view::<f32>()
            .ok()
            .and_then(|view| view.to_slice())
            .expect("inputs are allocated as contiguous f32 tensors of the spec's shape")
    }

    pub fn input_mut(&mut self, i: usize) -> &mut [f32] {
        self.inputs[i]
            .to_plain_array_view_mut::<f32>()
            .ok()
            .and_then(|view| view.into_slice())
            .expect("inputs are allocated as contiguous f32 tensors of the spec's shape")
    }

    /// Splits the matrix products over `pool` from now on, or (`None`) runs on the calling thread.
    pub fn use_pool(&mut self, pool: Option<&Arc<rayon::ThreadPool>>) {
        self.executor = pool.map_or(Executor::SingleThread, |p| Executor::MultiThread(p.clone()));
    }

    /// One run into `outputs` (the spec's buffers); the input copies, the run and the result
    /// tensors are charged to [`Scope::Engine`].
    pub fn run(&mut self, name: &str, outputs: &mut [Vec<f32>]) -> Result<(), InferError> {
        let (inputs, state, executor) = (&self.inputs, &mut self.state, &self.executor);
        in_scope(Scope::Engine, || {
            multithread_tract_scope(executor.clone(), || {
                let values: TVec<TValue> = inputs.iter().map(|t| t.clone().into_tvalue()).collect();
                let results = state.run(values).map_err(|e| tract_error(name, e))?;
                for (buffer, value) in outputs.iter_mut().zip(results.iter()) {
                    let view = value
                        .to_plain_array_view::<f32>()
                        .map_err(|e| tract_error(name, e))?;
                    for (dst, src) in buffer.iter_mut().zip(view.iter()) {
                        *dst = *src;
                    }
                }
                Ok(())
            })
        })
    }

    /// One run with each node's evaluation time (s) added to `seconds[node id]`.
    pub fn run_profiled(&mut self, name: &str, seconds: &mut [f64]) -> Result<(), InferError> {
        let (inputs, state, executor) = (&self.inputs, &mut self.state, &self.executor);
        multithread_tract_scope(executor.clone(), || {
            let values: TVec<TValue> = inputs.iter().map(|t| t.clone().into_tvalue()).collect();
            state
                .run_plan_with_eval(values, |ctx, op_state, node, node_inputs| {
                    let start = std::time::Instant::now();
                    let result = tract_onnx::tract_core::plan::eval(ctx, op_state, node, node_inputs);
                    if let Some(slot) = seconds.get_mut(node.id) {
                        *slot += start.elapsed().as_secs_f64();
                    }
                    result
                })
                .map(|_| ())
                .map_err(|e| tract_error(name, e))
        })
    }

    /// Every node of the optimised plan as (node name, op name), indexed by node id.
    pub fn nodes(&self) -> Vec<(String, String)> {
        self.plan
            .model()
            .nodes
            .iter()
            .map(|n| (n.name.clone(), n.op().name().to_string()))
            .collect()
    }
}
