//! Neural networks on tract or rten, per model spec: model specs (`models/*.toml`), loading with
//! checksum and signature checks, and runs into preallocated tensors. Pre/post-processing lives
//! in `vision`.

pub mod cpu;
mod network;
mod rten_engine;
mod spec;
mod tract_engine;
mod tract_ops;

pub use network::{Network, Pool};
pub use spec::{Engine, ModelSpec, Task, TensorSpec};

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum InferError {
    #[error("cannot read {path}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("model spec {path} is not valid: {message}")]
    Spec { path: PathBuf, message: String },
    #[error("{file}: sha256 is {actual}, the spec expects {expected} (re-run scripts/models/convert_all.sh or fix the spec)")]
    Checksum {
        file: PathBuf,
        expected: String,
        actual: String,
    },
    #[error("model {model} does not match its spec: {what}")]
    Mismatch { model: String, what: String },
    #[error("{engine} failed on model {model}: {message}")]
    Engine {
        engine: &'static str,
        model: String,
        message: String,
    },
}
