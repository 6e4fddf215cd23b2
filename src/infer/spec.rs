//! The model spec files in `models/`: what a network expects and how to decode what it returns.
//! Written by scripts/models/write_specs.py; the documentary fields are kept as text.

use super::InferError;
use crate::validate::{self, Interval, Invalid};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    FaceDetection,
    FaceLandmarks,
    IrisLandmarks,
    Gaze,
}

/// Which engine runs a network (`engine` in the spec; tract when absent).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Engine {
    #[default]
    Tract,
    Rten,
}

impl Engine {
    pub const ALL: [Engine; 2] = [Engine::Tract, Engine::Rten];

    pub fn name(self) -> &'static str {
        match self {
            Engine::Tract => "tract",
            Engine::Rten => "rten",
        }
    }

    /// The engine called `name`; an unknown name is refused naming `field` and the allowed names.
    pub fn parse(field: &str, name: &str) -> Result<Self, Invalid> {
        Self::ALL.into_iter().find(|e| e.name() == name).ok_or_else(|| {
            let allowed: Vec<_> = Self::ALL.iter().map(|e| format!("\"{}\"", e.name())).collect();
            Invalid::new(
                field,
                format!("is \"{name}\", expected one of {}", allowed.join(", ")),
            )
        })
    }
}

impl std::fmt::Display for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One input or output tensor.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct TensorSpec {
    pub name: String,
    pub shape: Vec<usize>,
    /// Per-channel normalisation for image inputs: value = (pixel − mean) / std on the 0..255 scale.
    #[serde(default)]
    pub mean: Vec<f32>,
    #[serde(default)]
    pub std: Vec<f32>,
    #[serde(default)]
    pub colour: Option<String>,
}

/// Dimensions a tensor may have, and each dimension's size: no network here has more than 8 axes
/// or an axis of more than 65536.
pub const TENSOR_RANK: std::ops::RangeInclusive<usize> = 1..=8;
pub const TENSOR_DIM: std::ops::RangeInclusive<usize> = 1..=65_536;
/// Elements one tensor may hold (256 MiB of f32): its buffer is allocated at load.
pub const MAX_TENSOR_ELEMENTS: usize = 1 << 26;
/// Per-channel mean on the 0..255 pixel scale.
pub const MEAN: Interval = Interval::closed(0.0, 255.0);
/// Per-channel std on the 0..255 scale: zero divides by zero, and below 0.01 one grey level
/// becomes a hundred units of input.
pub const STD: Interval = Interval::closed(0.01, 1000.0);

impl TensorSpec {
    /// Refuses a shape with no axis, a zero or huge axis, or more elements than
    /// [`MAX_TENSOR_ELEMENTS`]; and a normalisation of more than 3 channels, a mean outside
    /// [`MEAN`] or a std outside [`STD`]. `field` names the tensor (`input`, `outputs[1]`).
    pub fn validate(&self, field: &str) -> Result<(), Invalid> {
        validate::length(format!("{field}.shape"), self.shape.len(), TENSOR_RANK)?;
        let mut elements = 1usize;
        for (i, &dim) in self.shape.iter().enumerate() {
            validate::count(format!("{field}.shape[{i}]"), dim, TENSOR_DIM, "")?;
            elements = elements.saturating_mul(dim);
        }
        validate::count(
            format!("{field}.shape"),
            elements,
            1..=MAX_TENSOR_ELEMENTS,
            "elements in all",
        )?;
        for (name, values, interval) in [("mean", &self.mean, MEAN), ("std", &self.std, STD)] {
            let name = format!("{field}.{name}");
            validate::length(&*name, values.len(), 0..=3)?;
            let values: Vec<f64> = values.iter().map(|&v| f64::from(v)).collect();
            validate::numbers(&name, &values, interval)?;
        }
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ModelSpec {
    pub schema: u32,
    pub name: String,
    pub file: String,
    pub sha256: String,
    pub task: Task,
    pub precision: String,
    /// `"tract"` or `"rten"`, read as text so an unknown name gets our error; see [`ModelSpec::engine`].
    #[serde(default, rename = "engine")]
    engine_name: Option<String>,
    /// The engine on x86-64, when that is another: there tract runs the dynamic-int8
    /// convolutions with an op of ours whose integer product has a kernel for each CPU (AMX,
    /// AVX-512 VNNI, AVX2), faster than rten's on every one measured (docs/PERFORMANCE.md).
    #[serde(default)]
    engine_on_x86_64: Option<String>,
    pub licence: String,
    pub input: TensorSpec,
    #[serde(default)]
    pub extra_inputs: Vec<TensorSpec>,
    pub outputs: Vec<TensorSpec>,
    /// Decoder parameters; each decoder in `vision` reads its typed view of this table.
    pub decoder: toml::Table,
    #[serde(default)]
    pub normalisation: Option<toml::Table>,
    /// Where the spec was read from, so `file` resolves relative to it.
    #[serde(skip)]
    pub path: PathBuf,
    /// The engine `engine_name` names (checked at parse).
    #[serde(skip)]
    engine: Engine,
}

impl ModelSpec {
    pub fn load(path: &Path) -> Result<Self, InferError> {
        let text = std::fs::read_to_string(path).map_err(|source| InferError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::from_toml(&text, path)
    }

    /// Parses and checks a spec from TOML text, as [`ModelSpec::load`] does for a file; `path`
    /// is where `file` resolves from and what errors name.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, InferError> {
        let mut spec: ModelSpec = toml::from_str(text).map_err(|e| InferError::Spec {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        if spec.schema != 1 {
            return Err(InferError::Spec {
                path: path.to_owned(),
                message: format!("schema {} is not supported", spec.schema),
            });
        }
        spec.path = path.to_owned();
        spec.validate().map_err(|e| spec.error(e.to_string()))?;
        if let Some(name) = &spec.engine_name {
            spec.engine = Engine::parse("engine", name).map_err(|e| spec.error(e.to_string()))?;
        }
        if let Some(name) = spec.engine_on_x86_64.clone() {
            let engine = Engine::parse("engine_on_x86_64", &name).map_err(|e| spec.error(e.to_string()))?;
            if cfg!(target_arch = "x86_64") {
                spec.engine = engine;
                spec.engine_name = Some(name);
            }
        }
        Ok(spec)
    }

    /// Every tensor's shape and normalisation (see [`TensorSpec::validate`]); at least one output.
    pub fn validate(&self) -> Result<(), Invalid> {
        self.input.validate("input")?;
        for (i, extra) in self.extra_inputs.iter().enumerate() {
            extra.validate(&format!("extra_inputs[{i}]"))?;
        }
        validate::length("outputs", self.outputs.len(), 1..=64)?;
        for (i, output) in self.outputs.iter().enumerate() {
            output.validate(&format!("outputs[{i}]"))?;
        }
        Ok(())
    }

    /// The engine that runs this network.
    pub fn engine(&self) -> Engine {
        self.engine
    }

    /// The same spec on another engine (`bench models` times each network on each).
    pub fn on_engine(mut self, engine: Engine) -> Self {
        self.engine = engine;
        self.engine_name = Some(engine.name().to_owned());
        self
    }

    /// The ONNX file, resolved next to the spec.
    pub fn onnx_path(&self) -> PathBuf {
        self.path.parent().unwrap_or(Path::new(".")).join(&self.file)
    }

    /// All inputs in the order the network takes them.
    pub fn inputs(&self) -> impl Iterator<Item = &TensorSpec> {
        std::iter::once(&self.input).chain(&self.extra_inputs)
    }

    /// An error about this spec, naming its file.
    pub fn error(&self, message: impl Into<String>) -> InferError {
        InferError::Spec {
            path: self.path.clone(),
            message: message.into(),
        }
    }

    /// Refuses a network loaded for the wrong stage (e.g. a gaze model given as the detector).
    pub fn expect_task(&self, task: Task) -> Result<(), InferError> {
        if self.task == task {
            Ok(())
        } else {
            Err(self.error(format!("task is {:?}, not {task:?}", self.task)))
        }
    }

    /// A typed view of the decoder table.
    pub fn decoder_as<'de, T: Deserialize<'de>>(&self) -> Result<T, InferError> {
        self.decoder
            .clone()
            .try_into()
            .map_err(|e: toml::de::Error| InferError::Spec {
                path: self.path.clone(),
                message: format!("[decoder]: {e}"),
            })
    }

    /// A typed view of the normalisation table.
    pub fn normalisation_as<'de, T: Deserialize<'de>>(&self) -> Result<T, InferError> {
        let table = self.normalisation.clone().ok_or_else(|| InferError::Spec {
            path: self.path.clone(),
            message: "no [normalisation] table".into(),
        })?;
        table.try_into().map_err(|e: toml::de::Error| InferError::Spec {
            path: self.path.clone(),
            message: format!("[normalisation]: {e}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec_with(edit: impl Fn(&str) -> String) -> PathBuf {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(root.join("models/ethxgaze_resnet18_f32.toml")).unwrap();
        let dir = std::env::temp_dir().join(format!("nico-gaze-spec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("spec-{}.toml", name_of(&text, &edit)));
        std::fs::write(&path, edit(&text)).unwrap();
        path
    }

    /// A file name per edit, so parallel cases do not overwrite each other.
    fn name_of(text: &str, edit: &impl Fn(&str) -> String) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        edit(text).hash(&mut h);
        h.finish()
    }

    #[test]
    fn the_bundled_specs_load() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
        for entry in std::fs::read_dir(root).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                ModelSpec::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            }
        }
    }

    /// Issue #14: `std = [0, 0, 0]` was accepted (every input pixel became ±inf); a zero std, a
    /// negative or NaN mean or std, and a zero or absurd input size are refused naming the field.
    #[test]
    fn absurd_normalisation_and_shapes_are_refused_naming_the_field() {
        let cases: [(&str, &str, &str, &str); 8] = [
            (
                "std = [58.395, 57.12, 57.375]",
                "std = [0.0, 0.0, 0.0]",
                "input.std[0]",
                "[0.01, 1000]",
            ),
            (
                "std = [58.395, 57.12, 57.375]",
                "std = [58.395, -1.0, 57.375]",
                "input.std[1]",
                "[0.01, 1000]",
            ),
            (
                "std = [58.395, 57.12, 57.375]",
                "std = [58.395, 57.12, nan]",
                "input.std[2]",
                "[0.01, 1000]",
            ),
            (
                "mean = [123.675, 116.28, 103.53]",
                "mean = [-1.0, 116.28, 103.53]",
                "input.mean[0]",
                "[0, 255]",
            ),
            (
                "mean = [123.675, 116.28, 103.53]",
                "mean = [nan, 116.28, 103.53]",
                "input.mean[0]",
                "[0, 255]",
            ),
            (
                "shape = [1, 3, 224, 224]",
                "shape = [1, 3, 0, 224]",
                "input.shape[2]",
                "1..=65536",
            ),
            ("shape = [1, 3, 224, 224]", "shape = []", "input.shape", "1..=8"),
            (
                "shape = [1, 3, 224, 224]",
                "shape = [1, 3, 65536, 65536]",
                "input.shape",
                "1..=67108864",
            ),
        ];
        for (from, to, field, range) in cases {
            let path = spec_with(|text| {
                assert!(text.contains(from), "{from}");
                text.replacen(from, to, 1)
            });
            let message = ModelSpec::load(&path).unwrap_err().to_string();
            assert!(
                message.contains(&format!("`{field}`")) && message.contains(range),
                "{to}: {message}"
            );
        }
    }

    /// The spec with its `engine` line (if any) replaced by `line`.
    fn with_engine_line(line: &'static str) -> impl Fn(&str) -> String {
        move |text: &str| {
            let kept: Vec<&str> = text.lines().filter(|l| !l.starts_with("engine =")).collect();
            kept.join("\n")
                .replacen("precision = \"f32\"", &format!("precision = \"f32\"\n{line}"), 1)
        }
    }

    /// Issue #13: the engine is chosen per spec, tract unless it says otherwise; a name that is
    /// neither is refused naming the field and both engines.
    #[test]
    fn the_engine_is_tract_unless_the_spec_names_rten_and_nothing_else_is_accepted() {
        let engine = |line| ModelSpec::load(&spec_with(with_engine_line(line))).map(|s| s.engine());
        assert_eq!(engine("").unwrap(), Engine::Tract);
        assert_eq!(engine("engine = \"tract\"").unwrap(), Engine::Tract);
        assert_eq!(engine("engine = \"rten\"").unwrap(), Engine::Rten);
        for wrong in ["engine = \"onnxruntime\"", "engine = \"Rten\"", "engine = \"\""] {
            let message = engine(wrong).unwrap_err().to_string();
            assert!(
                message.contains("`engine`") && message.contains("\"tract\", \"rten\""),
                "{wrong}: {message}"
            );
        }
        let message = engine("engine = 2").unwrap_err().to_string();
        assert!(message.contains("engine"), "{message}");
    }

    /// `engine_on_x86_64` wins on x86-64 and is ignored elsewhere; a wrong name is refused on
    /// every CPU.
    #[test]
    fn the_x86_64_engine_is_taken_only_on_x86_64() {
        let engine = |line| ModelSpec::load(&spec_with(with_engine_line(line))).map(|s| s.engine());
        let chosen = engine("engine = \"rten\"\nengine_on_x86_64 = \"tract\"").unwrap();
        let expected = if cfg!(target_arch = "x86_64") {
            Engine::Tract
        } else {
            Engine::Rten
        };
        assert_eq!(chosen, expected);
        let message = engine("engine_on_x86_64 = \"vnni\"").unwrap_err().to_string();
        assert!(
            message.contains("`engine_on_x86_64`") && message.contains("\"tract\", \"rten\""),
            "{message}"
        );
    }
}
