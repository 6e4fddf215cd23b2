//! tract and rten vs onnxruntime on identical input tensors (fixtures by
//! scripts/models/make_parity_fixtures.py), the committed models' checksums, and the errors for a
//! model that does not match its spec or its engine.

use nico_gaze::infer::{Engine, InferError, ModelSpec, Network};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read_f32(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

fn manifest() -> Value {
    serde_json::from_str(
        &std::fs::read_to_string(root().join("tests/fixtures/models/manifest.json")).unwrap(),
    )
    .unwrap()
}

fn check_model(entry: &Value, engine: Engine) -> f32 {
    let dir = root().join("tests/fixtures/models");
    let spec = ModelSpec::load(&root().join(entry["spec"].as_str().unwrap())).unwrap();
    let mut net = Network::load(spec.on_engine(engine)).unwrap();
    for (i, input) in entry["inputs"].as_array().unwrap().iter().enumerate() {
        let data = read_f32(&dir.join(input["bin"].as_str().unwrap()));
        net.input_mut(i).copy_from_slice(&data);
    }
    net.run().unwrap();
    let mut worst_relative: f32 = 0.0;
    for (i, output) in entry["outputs"].as_array().unwrap().iter().enumerate() {
        let expected = read_f32(&dir.join(output["bin"].as_str().unwrap()));
        let got = net.output(i);
        assert_eq!(got.len(), expected.len());
        let max_abs = output["max_abs"].as_f64().unwrap() as f32;
        let worst = got
            .iter()
            .zip(&expected)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        // f32 models: |Δ| ≤ 1e-4 relative to the output's magnitude (logits reach 350);
        // int8 models: the manifest's own tolerance (ORT and tract round differently).
        let tolerance = if entry["name"].as_str().unwrap().contains("int8") {
            output["atol"].as_f64().unwrap() as f32
        } else {
            1e-4 * max_abs.max(1.0)
        };
        println!(
            "{} {} on {engine}: max |Δ| = {worst:.3e} (max |x| {max_abs:.1})",
            entry["name"], output["name"]
        );
        assert!(
            worst <= tolerance,
            "{} {} on {engine}: {worst} > {tolerance}",
            entry["name"],
            output["name"]
        );
        worst_relative = worst_relative.max(worst / max_abs.max(1.0));
    }
    worst_relative
}

fn entry(name: &str) -> Value {
    manifest()["models"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["name"] == name)
        .unwrap_or_else(|| panic!("{name} is not in the manifest"))
        .clone()
}

macro_rules! parity {
    ($test:ident, $engine:expr, $name:literal) => {
        #[test]
        fn $test() {
            check_model(&entry($name), $engine);
        }
    };
}

parity!(
    blazeface_short_matches_onnxruntime,
    Engine::Tract,
    "blazeface_short_128"
);
parity!(
    blazeface_full_matches_onnxruntime,
    Engine::Tract,
    "blazeface_full_192"
);
parity!(face_mesh_matches_onnxruntime, Engine::Tract, "face_mesh_192");
parity!(iris_matches_onnxruntime, Engine::Tract, "iris_64");
parity!(
    ethxgaze_f32_matches_onnxruntime,
    Engine::Tract,
    "ethxgaze_resnet18_f32"
);
parity!(
    ethxgaze_int8_matches_onnxruntime,
    Engine::Tract,
    "ethxgaze_resnet18_int8"
);
parity!(
    ethxgaze_dynint8_on_tract_matches_onnxruntime,
    Engine::Tract,
    "ethxgaze_resnet18_dynint8"
);
parity!(
    mpiigaze_matches_onnxruntime,
    Engine::Tract,
    "mpiigaze_resnet_preact"
);
parity!(
    retinaface_matches_onnxruntime,
    Engine::Tract,
    "retinaface_mnet025_640x360"
);

parity!(
    blazeface_short_on_rten_matches_onnxruntime,
    Engine::Rten,
    "blazeface_short_128"
);
parity!(
    blazeface_full_on_rten_matches_onnxruntime,
    Engine::Rten,
    "blazeface_full_192"
);
parity!(
    face_mesh_on_rten_matches_onnxruntime,
    Engine::Rten,
    "face_mesh_192"
);
parity!(iris_on_rten_matches_onnxruntime, Engine::Rten, "iris_64");
parity!(
    ethxgaze_f32_on_rten_matches_onnxruntime,
    Engine::Rten,
    "ethxgaze_resnet18_f32"
);
parity!(
    mpiigaze_on_rten_matches_onnxruntime,
    Engine::Rten,
    "mpiigaze_resnet_preact"
);
parity!(
    retinaface_on_rten_matches_onnxruntime,
    Engine::Rten,
    "retinaface_mnet025_640x360"
);

/// tract runs the MediaPipe networks with our pools, depthwise convolutions and PReLU
/// (`infer::tract_ops`), and with our 1 × 1 convolutions where the CPU has AVX2 + FMA, so the
/// parity tests above check those ops on real graphs; a tract upgrade that changed the
/// (decluttered) graph and silently stopped a swap fails here.
#[test]
fn the_mediapipe_networks_run_our_pools_and_prelus_on_tract() {
    for (name, prelus) in [
        ("face_mesh_192", true),
        ("iris_64", true),
        ("blazeface_short_128", false),
        ("blazeface_full_192", false),
    ] {
        let spec = ModelSpec::load(&root().join(format!("models/{name}.toml"))).unwrap();
        let net = Network::load(spec.on_engine(Engine::Tract)).unwrap();
        let ops: Vec<String> = net.nodes().into_iter().map(|(_, op)| op).collect();
        let count = |op: &str| ops.iter().filter(|o| o.as_str() == op).count();
        assert!(count("MaxPool2x2") > 0, "{name}: {ops:?}");
        assert!(count("Depthwise3x3") > 0, "{name}: {ops:?}");
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            assert!(count("Pointwise1x1") > 0, "{name}: {ops:?}");
        }
        assert!(
            ops.iter().all(|o| !o.contains("MaxPool") || o == "MaxPool2x2"),
            "{name}: {ops:?}"
        );
        if prelus {
            assert!(count("PerChannelPrelu") > 0, "{name}: {ops:?}");
            assert!(ops.iter().all(|o| !o.contains("Min+Mul")), "{name}: {ops:?}");
        }
    }
}

/// rten's int8 product is exact with VNNI and on ARM; on x86-64 without VNNI it is AVX2's
/// `vpmaddubsw`, which saturates (its output here was 9e13 off on a Zen 3), so there the spec
/// must pick another engine, and the parity holds only where rten is exact.
#[test]
fn ethxgaze_dynint8_on_rten_matches_onnxruntime_where_its_int8_is_exact() {
    let spec = ModelSpec::load(&root().join("models/ethxgaze_resnet18_dynint8.toml")).unwrap();
    if nico_gaze::infer::cpu::int8_dot_saturates() {
        assert_ne!(
            spec.engine(),
            Engine::Rten,
            "the spec picks rten where its int8 saturates"
        );
        println!("rten's parity not checked: x86-64 without VNNI, where its int8 product saturates");
        return;
    }
    check_model(&entry("ethxgaze_resnet18_dynint8"), Engine::Rten);
}

/// tract runs the dynamic-int8 ETH-XGaze with every `ConvInteger` chain fused into our op
/// (`infer::tract_ops::quant_conv`; tract cannot load the graph otherwise), so the parity test
/// above checks the op on the real graph; a change of the quantiser's pattern fails here.
#[test]
fn the_dynamic_int8_network_runs_every_convolution_fused_on_tract() {
    let spec = ModelSpec::load(&root().join("models/ethxgaze_resnet18_dynint8.toml")).unwrap();
    let net = Network::load(spec.on_engine(Engine::Tract)).unwrap();
    let ops: Vec<String> = net.nodes().into_iter().map(|(_, op)| op).collect();
    let fused = ops.iter().filter(|o| o.as_str() == "QuantConv").count();
    assert_eq!(fused, 19, "{ops:?}");
    assert!(
        ops.iter().all(|o| !o.contains("Quantize") && !o.contains("Cast")),
        "{ops:?}"
    );
    // Its one f32 convolution, the first, on AMX-BF16 tiles where the CPU has them, else on
    // our AVX-512 stem where it has that.
    let count = |op: &str| ops.iter().filter(|o| o.as_str() == op).count();
    let amx = nico_gaze::infer::cpu::amx_bf16();
    #[cfg(target_arch = "x86_64")]
    let avx512 = std::arch::is_x86_feature_detected!("avx512f");
    #[cfg(not(target_arch = "x86_64"))]
    let avx512 = false;
    assert_eq!(count("Bf16Conv"), usize::from(amx), "{ops:?}");
    assert_eq!(count("StemConv"), usize::from(!amx && avx512), "{ops:?}");
}

/// rten 0.27 has no QLinearConv: the int8 ETH-XGaze graph is refused at load, naming rten, the
/// model and the op, instead of failing on the first frame.
#[test]
fn the_int8_network_on_rten_is_refused_at_load_naming_the_op() {
    let spec = ModelSpec::load(&root().join("models/ethxgaze_resnet18_int8.toml")).unwrap();
    let e = match Network::load(spec.on_engine(Engine::Rten)) {
        Err(e) => e,
        Ok(_) => panic!("rten loaded the QLinearConv graph"),
    };
    let message = e.to_string();
    assert!(
        matches!(e, InferError::Engine { engine: "rten", .. })
            && message.contains("ethxgaze_resnet18_int8")
            && message.contains("QLinearConv"),
        "{message}"
    );
}

/// A spec checked on rten as on tract: a wrong input name or output shape is refused at load.
#[test]
fn a_model_that_does_not_match_its_spec_is_refused_by_rten_too() {
    let on_rten = |path: &Path| Network::load(ModelSpec::load(path).unwrap().on_engine(Engine::Rten));
    let name = edited_spec("rten-name", "name = \"input\"", "name = \"pixels\"");
    let e = on_rten(&name).err().expect("a wrong input name was accepted");
    assert!(
        matches!(&e, InferError::Mismatch { what, .. } if what.contains("pixels")),
        "{e}"
    );
    let shape = edited_spec("rten-shape", "shape = [1, 896, 16]", "shape = [1, 900, 16]");
    let e = on_rten(&shape).err().expect("a wrong output shape was accepted");
    assert!(
        matches!(&e, InferError::Mismatch { what, .. } if what.contains("900")),
        "{e}"
    );
    let sha = edited_spec("rten-sha", "sha256 = \"41ee", "sha256 = \"00ee");
    assert!(matches!(on_rten(&sha), Err(InferError::Checksum { .. })));
}

#[test]
fn every_committed_model_matches_its_spec_checksum() {
    let mut count = 0;
    for entry in std::fs::read_dir(root().join("models")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let spec = ModelSpec::load(&path).unwrap();
            let bytes = std::fs::read(spec.onnx_path()).unwrap();
            use sha2::Digest;
            let actual: String = sha2::Sha256::digest(&bytes)
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect();
            assert_eq!(actual, spec.sha256, "{}", path.display());
            count += 1;
        }
    }
    assert!(count >= 8, "found {count} model specs");
}

/// Writes a copy of the BlazeFace spec with one edit into a temp dir, pointing at the real ONNX.
fn edited_spec(tag: &str, from: &str, to: &str) -> PathBuf {
    let original = root().join("models/blazeface_short_128.toml");
    let text = std::fs::read_to_string(&original).unwrap();
    assert!(text.contains(from), "{from}");
    let onnx = root().join("models/blazeface_short_128.onnx");
    let text = text.replacen(from, to, 1).replace(
        "file = \"blazeface_short_128.onnx\"",
        &format!("file = \"{}\"", onnx.display()),
    );
    let dir = std::env::temp_dir().join(format!("nico-gaze-spec-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("spec.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn load_error(path: &Path) -> InferError {
    match Network::load(ModelSpec::load(path).unwrap()) {
        Err(e) => e,
        Ok(_) => panic!("a mismatched spec was accepted"),
    }
}

#[test]
fn a_model_that_does_not_match_its_spec_is_refused_with_the_mismatch_named() {
    let sha = edited_spec("sha", "sha256 = \"41ee", "sha256 = \"00ee");
    assert!(matches!(load_error(&sha), InferError::Checksum { .. }));
    let name = edited_spec("name", "name = \"input\"", "name = \"pixels\"");
    let e = load_error(&name);
    assert!(
        matches!(&e, InferError::Mismatch { what, .. } if what.contains("pixels")),
        "{e}"
    );
    let shape = edited_spec("shape", "shape = [1, 896, 16]", "shape = [1, 900, 16]");
    let e = load_error(&shape);
    assert!(
        matches!(&e, InferError::Mismatch { what, .. } if what.contains("900")),
        "{e}"
    );
    let count = edited_spec(
        "count",
        "[[outputs]]\nname = \"classificators\"",
        "[[outputs]]\nname = \"classificators\"\nshape = [1]\n[[outputs]]\nname = \"extra\"",
    );
    assert!(matches!(
        load_error(&count),
        InferError::Mismatch { .. } | InferError::Spec { .. }
    ));
    let missing = edited_spec("missing", "file = \"", "file = \"/nonexistent/");
    assert!(matches!(load_error(&missing), InferError::Read { .. }));
}
