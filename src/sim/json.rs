//! JSON files of the simulator (truth, manifests, face scans), with errors naming the file.

use super::SimError;
use serde::Serialize;
use std::path::Path;

pub fn write_json(path: &Path, value: &impl Serialize) -> Result<(), SimError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| SimError::Encode(e.to_string()))?;
    std::fs::write(path, text + "\n").map_err(|source| SimError::Write {
        path: path.to_owned(),
        source,
    })
}

pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, SimError> {
    let text = std::fs::read_to_string(path).map_err(|source| SimError::Read {
        path: path.to_owned(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| SimError::Parse {
        path: path.to_owned(),
        message: e.to_string(),
    })
}
