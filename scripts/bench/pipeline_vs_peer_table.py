#!/usr/bin/env python3
"""The one table of scripts/bench/pipeline_vs_peer.sh, from the JSON reports it left in DIR.

Unpaced: Rust fps (steps 1 and 5, the ratio uses their mean) against the peer's best per
profile, and in the accurate profile also the peer's best with the same ETH-XGaze precision as
Rust.  Paced: both curves side by side with the jitter control's p99 at each rate.
"""
import json
import pathlib
import sys


def load(d, name):
    path = d / name
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        sys.exit(f"{path}: {e} (run scripts/bench/pipeline_vs_peer.sh first)")


def reuse(run):
    """The run's one setting `--quick` varies: gaze reuse on (the default) or off."""
    return "reuse off" if run["configuration"].endswith("no gaze reuse") else "reuse on"


def rust_runs(report):
    """Each profile's unpaced default run (gaze reuse on); `--quick` also runs it with reuse off."""
    return {r["profile"]: r for r in report["runs"] if r["rate_hz"] is None and reuse(r) == "reuse on"}


def precision(model):
    return "int8" if model.endswith("int8") else "f32"


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: pipeline_vs_peer_table.py DIR")
    d = pathlib.Path(sys.argv[1])
    r1, r2 = rust_runs(load(d, "rust_unpaced_1.json")), rust_runs(load(d, "rust_unpaced_2.json"))
    sweep, curve = load(d, "peer_sweep.json"), load(d, "peer_curve.json")
    rust_curve = load(d, "rust_curve.json")
    peer_by_label = {r["label"]: r for r in sweep["runs"]}
    print(f"peer: {sweep['runtime']}; {len(sweep['runs'])} configurations")
    print("\nRust: each profile's default run (gaze reuse on).")
    print("\n| profile | Rust fps (before / after) | Rust p50 / p99 ms | peer's best | peer fps | peer p50 / p99 ms | Rust / peer best |")
    print("|---|---|---|---|---|---|---|")
    for profile in ("accurate", "light"):
        if profile not in r1 or profile not in r2:
            continue
        a, b = r1[profile], r2[profile]
        rust_fps = (a["fps"] + b["fps"]) / 2
        keys = [profile]
        if profile == "accurate":
            keys.append(f"accurate_{precision(a['gaze_model'])}")
        for key in dict.fromkeys(k for k in keys if k in sweep["best"]):
            peer = peer_by_label[sweep["best"][key]["label"]]
            what = "best" if key == profile else f"best with {a['gaze_model']}"
            print(f"| {profile} ({a['gaze_model']}) | {a['fps']:.1f} / {b['fps']:.1f} | "
                  f"{a['latency_p50_ms']:.1f} / {a['latency_p99_ms']:.1f} | {what}: {peer['label']} | {peer['fps']:.1f} | "
                  f"{peer['latency_ms']['p50']:.1f} / {peer['latency_ms']['p99']:.1f} | **{rust_fps / peer['fps']:.2f}×** |")
    controls = {c["rate_hz"]: c for c in rust_curve["controls"]}
    print("\n| profile | camera Hz | Rust (gaze reuse) | Rust fps | Rust p50 / p99 ms | peer | peer fps | peer p50 / p99 ms | control p99 ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rust_curve["runs"]:
        if r["rate_hz"] is None:
            continue
        peers = [p for p in curve["paced"] if p["settings"]["profile"] == r["profile"] and p["rate_hz"] == r["rate_hz"]]
        for p in peers or [None]:
            peer = ("— | — | —" if p is None else
                    f"{p['label']} | {p['fps']:.1f} | {p['latency_ms']['p50']:.1f} / {p['latency_ms']['p99']:.1f}")
            c = controls.get(r["rate_hz"])
            print(f"| {r['profile']} | {r['rate_hz']:g} | {reuse(r).removeprefix('reuse ')} | {r['fps']:.1f} | {r['latency_p50_ms']:.1f} / "
                  f"{r['latency_p99_ms']:.1f} | {peer} | {'—' if c is None else format(c['p99_ms'], '.1f')} |")


if __name__ == "__main__":
    main()
