//! The README's main command on the bundled stream (`data/replay`: a 3D head following the
//! paper's protocol), scored by `run` itself against the stream's truth. The per-person
//! correction was fitted on a different stream (`data/replay-calib`), so nothing is fitted and
//! scored on the same frames.

use std::process::Command;

/// Runs `nico-gaze run ARGS` and returns its `truth:` line.
fn truth_line(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_nico-gaze"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .arg("run")
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let gaze_lines = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| l.starts_with("gaze "))
        .count();
    assert_eq!(gaze_lines, 50, "one gaze message per bundled frame");
    stderr
        .lines()
        .find_map(|l| l.strip_prefix("truth: ").map(str::to_owned))
        .unwrap_or_else(|| panic!("no truth line: {stderr}"))
}

/// The number right before `unit` after `label` in a truth line.
fn number_after(line: &str, label: &str, unit: &str) -> f64 {
    let rest = &line[line.find(label).unwrap_or_else(|| panic!("{label} in {line}")) + label.len()..];
    let end = rest.find(unit).unwrap();
    rest[..end]
        .trim()
        .parse()
        .unwrap_or_else(|_| panic!("{label}: {line}"))
}

#[test]
fn the_bundled_stream_is_read_within_the_papers_distances_after_a_user_correction() {
    for (profile, limit_mm) in [("light", 150.0), ("accurate", 120.0)] {
        let calib = format!("data/replay-calib/obama-{profile}.toml");
        let line = truth_line(&["--profile", profile, "--user-calib", &calib]);
        println!("{profile}: {line}");
        let median = number_after(&line, "median hit", "mm");
        assert!(median <= limit_mm, "{profile}: median hit {median} mm: {line}");
        let on_cell = number_after(&line, "on a cell", "%");
        assert!(on_cell >= 15.0, "{profile}: {line}");
    }
}

#[test]
fn without_the_correction_the_light_profile_misses_the_table() {
    // MPIIGaze, trained on people looking at a laptop screen, does not follow a gaze 40° down
    // to the table (docs/EVALUATION.md): its rays land far short of the display.
    let line = truth_line(&["--profile", "light"]);
    let median = number_after(&line, "median hit", "mm");
    assert!(median > 300.0, "{line}");
    let accurate = truth_line(&["--profile", "accurate"]);
    assert!(number_after(&accurate, "median hit", "mm") < median, "{accurate}");
}
