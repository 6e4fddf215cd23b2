//! A counting global allocator, so tests and `nico-gaze bench` can prove the loop's fixed-memory
//! claim. Each thread charges its allocations to a scope: the pipeline's worker threads to
//! [`Scope::Ours`], the inference engines' runs to [`Scope::Engine`] — tract's on the calling
//! thread and its pool (split parts a pipeline worker steals run in that worker's scope, and
//! allocate nothing after their first run), rten's on its own pools' threads; both allocate per run, which is measured
//! and reported, not ours to remove — and every other thread (a test harness, a logger) to
//! [`Scope::Unattributed`].

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};

/// Who an allocation is charged to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    Ours = 0,
    Engine = 1,
    Unattributed = 2,
}

static COUNT: [AtomicU64; 3] = [const { AtomicU64::new(0) }; 3];
static BYTES: [AtomicU64; 3] = [const { AtomicU64::new(0) }; 3];
static LIVE: AtomicI64 = AtomicI64::new(0);
static PEAK: AtomicI64 = AtomicI64::new(0);
/// Sizes of the latest allocations charged to us, newest at `OURS_NEXT - 1`: a first clue when a
/// fixed-memory test fails.
static OURS_SIZES: [AtomicU64; 8] = [const { AtomicU64::new(0) }; 8];
static OURS_NEXT: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static CURRENT: Cell<usize> = const { Cell::new(Scope::Unattributed as usize) };
}

/// Install with `#[global_allocator] static A: CountingAllocator = CountingAllocator;`.
pub struct CountingAllocator;

fn record(size: usize) {
    let scope = CURRENT
        .try_with(|c| c.get())
        .unwrap_or(Scope::Unattributed as usize);
    COUNT[scope].fetch_add(1, Ordering::Relaxed);
    if scope == 0 {
        let i = OURS_NEXT.fetch_add(1, Ordering::Relaxed) as usize % OURS_SIZES.len();
        OURS_SIZES[i].store(size as u64, Ordering::Relaxed);
    }
    BYTES[scope].fetch_add(size as u64, Ordering::Relaxed);
    let live = LIVE.fetch_add(size as i64, Ordering::Relaxed) + size as i64;
    PEAK.fetch_max(live, Ordering::Relaxed);
}

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        record(layout.size());
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        record(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size() as i64, Ordering::Relaxed);
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        record(new_size);
        LIVE.fetch_sub(layout.size() as i64, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Charges this thread's allocations to `scope` from now on (the pipeline's workers call it at start).
pub fn set_thread_scope(scope: Scope) {
    let _ = CURRENT.try_with(|c| c.set(scope as usize));
}

/// Runs `f` with this thread's allocations charged to `scope`.
pub fn in_scope<R>(scope: Scope, f: impl FnOnce() -> R) -> R {
    let previous = CURRENT.with(|c| c.replace(scope as usize));
    let result = f();
    CURRENT.with(|c| c.set(previous));
    result
}

/// Sizes of the most recent allocations charged to us (up to 8, oldest first).
pub fn recent_sizes_ours() -> [u64; 8] {
    let next = OURS_NEXT.load(Ordering::Relaxed) as usize;
    std::array::from_fn(|k| OURS_SIZES[(next + k) % OURS_SIZES.len()].load(Ordering::Relaxed))
}

/// Bytes live on the heap now.
pub fn live_bytes() -> i64 {
    LIVE.load(Ordering::Relaxed)
}

/// Restarts the peak from what is live now, so a later [`Snapshot::peak_bytes`] is the peak
/// of what ran in between.
pub fn reset_peak() {
    PEAK.store(LIVE.load(Ordering::Relaxed), Ordering::Relaxed);
}

/// Totals since start (all zero unless [`CountingAllocator`] is the global allocator).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Snapshot {
    pub ours: u64,
    pub engine: u64,
    pub ours_bytes: u64,
    pub engine_bytes: u64,
    /// Allocations on threads that are not the pipeline's.
    pub unattributed: u64,
    /// Largest number of bytes live at once.
    pub peak_bytes: i64,
}

pub fn snapshot() -> Snapshot {
    Snapshot {
        ours: COUNT[0].load(Ordering::Relaxed),
        engine: COUNT[1].load(Ordering::Relaxed),
        ours_bytes: BYTES[0].load(Ordering::Relaxed),
        engine_bytes: BYTES[1].load(Ordering::Relaxed),
        unattributed: COUNT[2].load(Ordering::Relaxed),
        peak_bytes: PEAK.load(Ordering::Relaxed),
    }
}

impl std::ops::Sub for Snapshot {
    type Output = Snapshot;

    fn sub(self, earlier: Snapshot) -> Snapshot {
        Snapshot {
            ours: self.ours - earlier.ours,
            engine: self.engine - earlier.engine,
            ours_bytes: self.ours_bytes - earlier.ours_bytes,
            engine_bytes: self.engine_bytes - earlier.engine_bytes,
            unattributed: self.unattributed - earlier.unattributed,
            peak_bytes: self.peak_bytes,
        }
    }
}
