//! One loaded network on the engine its spec names (tract or rten): verified against the spec
//! (sha256, input and output names and shapes), with input and output buffers allocated once.
//! Both engines still allocate inside each run (docs/PERFORMANCE.md).

use super::{rten_engine::RtenNet, spec::Engine, spec::ModelSpec, tract_engine::TractNet, InferError};
use sha2::{Digest, Sha256};
use std::sync::Arc;

pub struct Network {
    spec: ModelSpec,
    net: EngineNet,
    outputs: Vec<Vec<f32>>,
    /// Threads a run is split over now (1 unless [`Network::use_pool`] gave it a pool).
    threads: usize,
    /// Whether those are the caller's threads ([`Network::pool_beside`]).
    on_lent_pool: bool,
}

/// Boxed, both: each engine's state is a few hundred bytes of a different size, allocated once at load.
enum EngineNet {
    Tract(Box<TractNet>),
    Rten(Box<RtenNet>),
}

/// Threads for one engine's runs, started once by [`Network::start_pool`] or lent by the caller
/// ([`Network::pool_beside`]); clones share them.
#[derive(Clone)]
pub struct Pool {
    threads: usize,
    /// The caller's own threads, not the engine's: they take the network's split work only
    /// when they have none of their own.
    lent: bool,
    engine: EnginePool,
}

#[derive(Clone)]
enum EnginePool {
    Tract(Arc<rayon::ThreadPool>),
    Rten(Arc<rten::ThreadPool>),
}

impl Pool {
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Whether these are the caller's threads ([`Network::pool_beside`]).
    pub fn lent(&self) -> bool {
        self.lent
    }
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

impl Network {
    /// Loads the spec's ONNX file on the spec's engine, checks its sha256, its input/output names
    /// and shapes; an rten network also runs once here, so a wrong output shape is refused at load.
    pub fn load(spec: ModelSpec) -> Result<Self, InferError> {
        let path = spec.onnx_path();
        let bytes = std::fs::read(&path).map_err(|source| InferError::Read {
            path: path.clone(),
            source,
        })?;
        let actual = sha256_hex(&bytes);
        if actual != spec.sha256 {
            return Err(InferError::Checksum {
                file: path,
                expected: spec.sha256.clone(),
                actual,
            });
        }
        let net = match spec.engine() {
            Engine::Tract => EngineNet::Tract(Box::new(TractNet::load(&spec, &bytes)?)),
            Engine::Rten => EngineNet::Rten(Box::new(RtenNet::load(&spec, bytes)?)),
        };
        let outputs = spec.outputs.iter().map(|t| vec![0.0; t.len()]).collect();
        let mut network = Self {
            spec,
            net,
            outputs,
            threads: 1,
            on_lent_pool: false,
        };
        if matches!(network.net, EngineNet::Rten(_)) {
            network.run()?;
        }
        Ok(network)
    }

    pub fn spec(&self) -> &ModelSpec {
        &self.spec
    }

    /// Input `i` as a flat mutable slice in the spec's layout, to be filled before [`Network::run`].
    pub fn input_mut(&mut self, i: usize) -> &mut [f32] {
        match &mut self.net {
            EngineNet::Tract(net) => net.input_mut(i),
            EngineNet::Rten(net) => net.input_mut(i),
        }
    }

    /// Input `i` as [`Network::input_mut`] fills it (kept across runs).
    pub fn input(&self, i: usize) -> &[f32] {
        match &self.net {
            EngineNet::Tract(net) => net.input(i),
            EngineNet::Rten(net) => net.input(i),
        }
    }

    /// Runs the network on the current inputs; the results land in [`Network::output`]. What the
    /// engine allocates inside is charged to [`crate::alloc_count::Scope::Engine`].
    pub fn run(&mut self) -> Result<(), InferError> {
        match &mut self.net {
            EngineNet::Tract(net) => net.run(&self.spec.name, &mut self.outputs),
            EngineNet::Rten(net) => net.run(&self.spec, &mut self.outputs),
        }
    }

    /// Output `i` of the last run, flat in the spec's layout.
    pub fn output(&self, i: usize) -> &[f32] {
        &self.outputs[i]
    }

    /// Starts `threads` threads for this network's engine (charged to the engine in the
    /// allocation counts), for [`Network::use_pool`]; nothing uses them until then.
    pub fn start_pool(&self, threads: usize) -> Result<Pool, InferError> {
        let engine = match &self.net {
            EngineNet::Tract(_) => EnginePool::Tract(super::tract_engine::pool(threads, &self.spec.name)?),
            EngineNet::Rten(_) => EnginePool::Rten(super::rten_engine::pool(threads)),
        };
        Ok(Pool {
            threads,
            lent: false,
            engine,
        })
    }

    /// A pool for this network beside the caller's `workers`: tract's runs split over those very
    /// threads (rayon's work stealing: a worker busy with its own job takes the network's split
    /// work only once it is done, so the caller's threads are never outnumbered); rten has a
    /// pool type of its own, so it gets [`Network::start_pool`]'s.
    pub fn pool_beside(&self, workers: &Arc<rayon::ThreadPool>) -> Result<Pool, InferError> {
        match &self.net {
            EngineNet::Tract(_) => Ok(Pool {
                threads: workers.current_num_threads(),
                lent: true,
                engine: EnginePool::Tract(Arc::clone(workers)),
            }),
            EngineNet::Rten(_) => self.start_pool(workers.current_num_threads()),
        }
    }

    /// Splits each run over `pool` from now on, or (`None`) runs it on one thread. A pool started
    /// for the other engine is refused.
    pub fn use_pool(&mut self, pool: Option<&Pool>) -> Result<(), InferError> {
        match (&mut self.net, pool.map(|p| &p.engine)) {
            (EngineNet::Tract(net), None) => net.use_pool(None),
            (EngineNet::Tract(net), Some(EnginePool::Tract(p))) => net.use_pool(Some(p)),
            (EngineNet::Rten(net), None) => net.use_pool(None),
            (EngineNet::Rten(net), Some(EnginePool::Rten(p))) => net.use_pool(Some(p)),
            _ => {
                return Err(InferError::Mismatch {
                    model: self.spec.name.clone(),
                    what: format!("a thread pool of the other engine, not {}", self.spec.engine()),
                })
            }
        }
        self.threads = pool.map_or(1, Pool::threads);
        self.on_lent_pool = pool.is_some_and(|p| p.lent);
        Ok(())
    }

    /// Threads each run is split over now.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Whether those threads are the caller's ([`Network::pool_beside`]), not the engine's own.
    pub fn on_lent_pool(&self) -> bool {
        self.on_lent_pool
    }

    /// Runs the network once as [`Network::run`] does, adding each node's evaluation time (s) to
    /// `seconds[node id]` (`seconds` has [`Network::nodes`]' length): the per-op profile of
    /// `nico-gaze bench profile`, tract's only. The outputs are left as they were.
    pub fn run_profiled(&mut self, seconds: &mut [f64]) -> Result<(), InferError> {
        match &mut self.net {
            EngineNet::Tract(net) => net.run_profiled(&self.spec.name, seconds),
            EngineNet::Rten(_) => Err(InferError::Engine {
                engine: "rten",
                model: self.spec.name.clone(),
                message: "the per-node profile is tract's only".into(),
            }),
        }
    }

    /// Every node of tract's optimised plan as (node name, op name), indexed by node id; none on rten.
    pub fn nodes(&self) -> Vec<(String, String)> {
        match &self.net {
            EngineNet::Tract(net) => net.nodes(),
            EngineNet::Rten(_) => Vec::new(),
        }
    }
}
