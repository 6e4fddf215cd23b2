//! `nico-gaze bench profile`: where each network's time goes inside tract. Every node of the
//! optimised plan is timed over N runs (after a warm-up) and the times are summed per op kind, so
//! docs/PERFORMANCE.md can say which ops dominate and compare them with onnxruntime's own
//! profile of the same model (scripts/bench/ort_profile.py).

use super::{fill_pattern, on_threads, specs_matching};
use crate::infer::{Engine, InferError, Network};
use std::collections::BTreeMap;
use std::path::Path;

/// How many of the slowest nodes a profile lists by name.
const TOP_NODES: usize = 8;

/// One op kind's share of a network's time.
#[derive(Debug, Clone, PartialEq)]
pub struct OpTime {
    /// tract's op name in the optimised plan (e.g. `OptMatMul`, `Conv`, `OptBinUnicast`).
    pub op: String,
    pub nodes: usize,
    /// Mean time per run, ms.
    pub ms: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct NodeTime {
    pub name: String,
    pub op: String,
    pub ms: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ModelProfile {
    pub name: String,
    pub precision: String,
    pub threads: usize,
    pub runs: usize,
    /// Sum over the nodes of their mean time per run, ms (the plan's overhead between nodes is
    /// not in it).
    pub total_ms: f64,
    /// Op kinds, slowest first.
    pub ops: Vec<OpTime>,
    /// The slowest nodes, slowest first.
    pub top: Vec<NodeTime>,
}

/// Profiles every spec in `models_dir` whose name contains `filter` in tract (whatever engine the
/// spec names: the per-node profile is tract's), once per entry of `threads`.
pub fn profile_models(
    models_dir: &Path,
    filter: &str,
    warmup: usize,
    runs: usize,
    threads: &[usize],
) -> Result<Vec<ModelProfile>, InferError> {
    let mut out = Vec::new();
    for spec in specs_matching(models_dir, filter)? {
        let mut net = Network::load(spec.on_engine(Engine::Tract))?;
        for i in 0..net.spec().inputs().count() {
            fill_pattern(net.input_mut(i));
        }
        for &threads in threads {
            let profile = on_threads(&mut net, threads.max(1), |net| profile_network(net, warmup, runs))?;
            out.push(ModelProfile { threads, ..profile });
        }
    }
    Ok(out)
}

fn profile_network(net: &mut Network, warmup: usize, runs: usize) -> Result<ModelProfile, InferError> {
    for _ in 0..warmup {
        net.run()?;
    }
    let nodes = net.nodes();
    let mut seconds = vec![0.0; nodes.len()];
    for _ in 0..runs {
        net.run_profiled(&mut seconds)?;
    }
    let per_run_ms = |s: f64| s * 1e3 / runs.max(1) as f64;
    let mut by_op: BTreeMap<&str, (usize, f64)> = BTreeMap::new();
    for ((_, op), s) in nodes.iter().zip(&seconds) {
        let entry = by_op.entry(op).or_default();
        entry.0 += 1;
        entry.1 += per_run_ms(*s);
    }
    let mut ops: Vec<OpTime> = by_op
        .into_iter()
        .map(|(op, (nodes, ms))| OpTime {
            op: op.to_owned(),
            nodes,
            ms,
        })
        .collect();
    ops.sort_by(|a, b| b.ms.total_cmp(&a.ms));
    let mut top: Vec<NodeTime> = nodes
        .into_iter()
        .zip(&seconds)
        .map(|((name, op), s)| NodeTime {
            name,
            op,
            ms: per_run_ms(*s),
        })
        .collect();
    top.sort_by(|a, b| b.ms.total_cmp(&a.ms));
    top.truncate(TOP_NODES);
    Ok(ModelProfile {
        name: net.spec().name.clone(),
        precision: net.spec().precision.clone(),
        threads: 1,
        runs,
        total_ms: ops.iter().map(|o| o.ms).sum(),
        ops,
        top,
    })
}

/// Markdown: per model, the op kinds that take at least 1 % of its time, then the slowest nodes.
pub fn report(profiles: &[ModelProfile]) -> String {
    let mut s = String::new();
    for p in profiles {
        s += &format!(
            "### {} ({}, {} thread{}, {} runs): {:.2} ms in nodes\n\n| op | nodes | ms/run | share |\n|---|---|---|---|\n",
            p.name,
            p.precision,
            p.threads,
            if p.threads == 1 { "" } else { "s" },
            p.runs,
            p.total_ms
        );
        let share = |ms: f64| 100.0 * ms / p.total_ms.max(f64::MIN_POSITIVE);
        let (shown, rest): (Vec<&OpTime>, Vec<&OpTime>) = p.ops.iter().partition(|o| share(o.ms) >= 1.0);
        for o in shown {
            s += &format!(
                "| {} | {} | {:.3} | {:.1} % |\n",
                o.op,
                o.nodes,
                o.ms,
                share(o.ms)
            );
        }
        if !rest.is_empty() {
            let ms: f64 = rest.iter().map(|o| o.ms).sum();
            let nodes: usize = rest.iter().map(|o| o.nodes).sum();
            s += &format!(
                "| {} other kinds | {nodes} | {ms:.3} | {:.1} % |\n",
                rest.len(),
                share(ms)
            );
        }
        s += "\nslowest nodes: ";
        let top: Vec<String> = p
            .top
            .iter()
            .map(|n| format!("`{}` ({}) {:.3} ms", n.name, n.op, n.ms))
            .collect();
        s += &top.join(", ");
        s += "\n\n";
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_node_of_a_real_network_is_timed_and_counted_once() {
        let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
        let profiles = profile_models(&models, "mpiigaze", 1, 3, &[1]).unwrap();
        assert_eq!(profiles.len(), 1);
        let p = &profiles[0];
        let spec = crate::infer::ModelSpec::load(&models.join("mpiigaze_resnet_preact.toml")).unwrap();
        let nodes = Network::load(spec.on_engine(Engine::Tract))
            .unwrap()
            .nodes()
            .len();
        assert_eq!(p.ops.iter().map(|o| o.nodes).sum::<usize>(), nodes);
        assert!(p.total_ms > 0.0 && p.ops.iter().all(|o| o.ms >= 0.0));
        assert!(p.ops.windows(2).all(|w| w[0].ms >= w[1].ms), "slowest first");
        assert_eq!(p.top.len(), TOP_NODES.min(nodes));
        let text = report(&profiles);
        assert!(
            text.contains("mpiigaze_resnet_preact") && text.contains(&p.ops[0].op),
            "{text}"
        );
    }
}
