//! Progress of long offline steps (board detection, dataset evaluation), reported through a trait
//! so the library draws nothing itself: the binary shows a bar, tests and scripts pass
//! [`NoProgress`].

/// Receives a task's size and its steps; called from worker threads, hence `Sync`.
pub trait Progress: Sync {
    /// A task of `steps` steps starts.
    fn start(&self, steps: u64);
    /// One more step is done.
    fn step(&self);
    /// The task is over (done or failed).
    fn finish(&self);
}

/// Reports nothing.
pub struct NoProgress;

impl Progress for NoProgress {
    fn start(&self, _steps: u64) {}
    fn step(&self) {}
    fn finish(&self) {}
}
