//! The counting allocator charges what an engine's own thread pool allocates to the engine:
//! a network split over a 2-thread pool (rten's for ETH-XGaze, tract's `multithread-mm` for the
//! face mesh) allocates in those threads, and a pool thread left unmarked would show up as
//! "unattributed" — the pipeline's zero-per-frame check (`pipeline_alloc`) sees only ours.
//! One test per binary: the counter is process-wide.

use nico_gaze::alloc_count::{self, CountingAllocator};
use nico_gaze::infer::{Engine, ModelSpec, Network};
use std::path::PathBuf;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

const RUNS: usize = 5;

fn network(name: &str, engine: Engine) -> Network {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let spec = ModelSpec::load(&root.join(format!("models/{name}.toml"))).unwrap();
    Network::load(spec.on_engine(engine)).unwrap()
}

/// Runs `net` on a pool of its engine and returns what the runs allocated, by scope.
fn allocations_on_a_pool(mut net: Network) -> alloc_count::Snapshot {
    let pool = net.start_pool(2).unwrap();
    net.use_pool(Some(&pool)).unwrap();
    assert_eq!(net.threads(), 2);
    net.run().unwrap(); // warm-up: buffers sized on the first run
    alloc_count::in_scope(alloc_count::Scope::Ours, || {
        let before = alloc_count::snapshot();
        for _ in 0..RUNS {
            net.run().unwrap();
        }
        alloc_count::snapshot() - before
    })
}

#[test]
fn an_engine_pool_allocates_as_the_engine_never_unattributed() {
    for (name, engine) in [
        ("ethxgaze_resnet18_dynint8", Engine::Rten),
        ("face_mesh_192", Engine::Tract),
    ] {
        let used = allocations_on_a_pool(network(name, engine));
        println!(
            "{name} on {engine}, 2-thread pool, {RUNS} runs: engine {} allocations, ours {}, unattributed {}",
            used.engine, used.ours, used.unattributed
        );
        assert!(used.engine > 0, "{name}: no engine allocations counted: {used:?}");
        assert_eq!(
            used.unattributed, 0,
            "{name}: pool threads not charged to the engine: {used:?}"
        );
        assert_eq!(
            used.ours, 0,
            "{name}: the engine's run was charged to us: {used:?}"
        );
    }
}
