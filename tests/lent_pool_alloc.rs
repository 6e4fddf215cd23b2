//! A tract network split over the caller's own workers (`Network::pool_beside`, the live loop's
//! gaze network) runs part of each run on a worker thread that charges its allocations to us:
//! whatever the stolen parts allocate would show up as ours, and the loop's zero-per-frame
//! check (`pipeline_alloc`) would count the engine's work. They allocate nothing. One test per
//! binary: the counter is process-wide.

use nico_gaze::alloc_count::{self, CountingAllocator, Scope};
use nico_gaze::infer::{Engine, ModelSpec, Network};
use std::path::PathBuf;
use std::sync::Arc;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

const RUNS: usize = 20;
/// Runs before counting: buffers sized on the first, each thread's scratch on the first part it steals.
const WARM_UP: usize = 20;

fn network(name: &str, engine: Engine) -> Network {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let spec = ModelSpec::load(&root.join(format!("models/{name}.toml"))).unwrap();
    Network::load(spec.on_engine(engine)).unwrap()
}

#[test]
fn a_tract_network_on_lent_workers_allocates_nothing_of_ours_and_rten_gets_its_own() {
    let workers = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .start_handler(|_| alloc_count::set_thread_scope(Scope::Ours))
            .build()
            .unwrap(),
    );
    let rten = network("mpiigaze_resnet_preact", Engine::Rten);
    assert!(!rten.pool_beside(&workers).is_ok_and(|p| {
        let mut rten = rten;
        rten.use_pool(Some(&p)).unwrap();
        rten.on_lent_pool()
    }));

    let mut net = network("ethxgaze_resnet18_dynint8", Engine::Tract);
    let pool = net.pool_beside(&workers).unwrap();
    net.use_pool(Some(&pool)).unwrap();
    assert_eq!((net.threads(), net.on_lent_pool()), (2, true));
    // On a worker, as the loop runs it: the other worker steals the split parts.
    let used = workers.install(|| {
        for _ in 0..WARM_UP {
            net.run().unwrap();
        }
        let before = alloc_count::snapshot();
        for _ in 0..RUNS {
            net.run().unwrap();
        }
        alloc_count::snapshot() - before
    });
    println!(
        "ETH-XGaze dynint8 on tract, 2 lent workers, {RUNS} runs: engine {} allocations, ours {}, unattributed {}",
        used.engine, used.ours, used.unattributed
    );
    assert!(used.engine > 0, "no engine allocations counted: {used:?}");
    assert_eq!(used.ours, 0, "the split parts allocated as ours: {used:?}");
    assert_eq!(used.unattributed, 0, "{used:?}");
}
