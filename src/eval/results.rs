//! The results file: one row per (pair, method) with the paper code's per-sample fields (so its
//! notebooks read ours), plus the cell logic and, on simulated data, the head-point error.
//! Distances are mm, angles degrees, points and directions in the left camera frame.

use super::dataset::Skipped;
use super::metrics::{Scored, Summary};
use super::{read_text, write_bytes, EvalError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const RESULTS_SCHEMA: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleResult {
    pub index: usize,
    pub method: String,
    pub participant: String,
    pub session: String,
    pub target: u8,
    pub glasses: bool,
    pub fname_l: String,
    pub fname_r: String,
    /// The estimated head point the ray starts from (`null`: no face or no head point).
    pub head_point: Option<[f64; 3]>,
    /// Target centre.
    pub view_point: [f64; 3],
    /// From `head_point` to `view_point` (the paper's ground truth).
    pub gt_direction: Option<[f64; 3]>,
    pub est_direction: Option<[f64; 3]>,
    /// The paper's unconstrained ray ∩ plane (may lie behind the head).
    pub intersection_point: Option<[f64; 3]>,
    pub distance_error_3d: Option<f64>,
    pub angular_error_3d: Option<f64>,
    pub angular_error_2d: Option<f64>,
    /// Constrained hit (α > 0) in table mm, and the target square it lies in.
    pub hit_table: Option<[f64; 2]>,
    pub cell: Option<u8>,
    /// |estimated − true head|, mm (simulated data only).
    pub head_error_mm: Option<f64>,
}

impl Scored for SampleResult {
    fn estimated(&self) -> bool {
        self.est_direction.is_some()
    }
    fn angular_3d(&self) -> Option<f64> {
        self.angular_error_3d
    }
    fn angular_2d(&self) -> Option<f64> {
        self.angular_error_2d
    }
    fn distance_mm(&self) -> Option<f64> {
        self.distance_error_3d
    }
    fn hit_table(&self) -> bool {
        self.hit_table.is_some()
    }
    fn correct_cell(&self) -> bool {
        self.cell == Some(self.target)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalResults {
    pub schema: u32,
    pub dataset: String,
    pub calibration: String,
    /// Where head points came from: `pipeline`, `truth` or `projected`.
    pub head_source: String,
    pub methods: Vec<String>,
    pub pairs: usize,
    pub skipped: Vec<Skipped>,
    pub samples: Vec<SampleResult>,
}

/// A named subset of the samples.
pub type Subset = (String, fn(&SampleResult) -> bool);

impl EvalResults {
    pub fn load(path: &Path) -> Result<Self, EvalError> {
        let text = read_text(path)?;
        let results: Self = serde_json::from_str(&text).map_err(|source| EvalError::Json {
            path: path.to_owned(),
            source,
        })?;
        if results.schema != RESULTS_SCHEMA {
            return Err(EvalError::Parse {
                path: path.to_owned(),
                message: format!("schema {} (expected {RESULTS_SCHEMA})", results.schema),
            });
        }
        Ok(results)
    }

    pub fn save_json(&self, path: &Path) -> Result<(), EvalError> {
        let text = serde_json::to_string_pretty(self).map_err(|e| EvalError::Invalid(e.to_string()))?;
        write_bytes(path, text.as_bytes())
    }

    pub fn of_method<'a>(&'a self, method: &'a str) -> impl Iterator<Item = &'a SampleResult> + 'a {
        self.samples.iter().filter(move |s| s.method == method)
    }

    /// Summary per method over the samples `keep` selects.
    pub fn summaries(&self, keep: impl Fn(&SampleResult) -> bool) -> Vec<(String, Summary)> {
        self.methods
            .iter()
            .map(|m| (m.clone(), Summary::of(self.of_method(m).filter(|s| keep(s)))))
            .collect()
    }

    /// Per (method, key) summaries, keys sorted: per participant or per target cell.
    pub fn summaries_by<K: Ord + Clone>(
        &self,
        key: impl Fn(&SampleResult) -> K,
    ) -> BTreeMap<(String, K), Summary> {
        let mut groups: BTreeMap<(String, K), Vec<&SampleResult>> = BTreeMap::new();
        for s in &self.samples {
            groups.entry((s.method.clone(), key(s))).or_default().push(s);
        }
        groups.into_iter().map(|(k, v)| (k, Summary::of(v))).collect()
    }

    /// Mean head-point error over samples that have it (one method's rows: each pair once).
    pub fn head_error_mm(&self) -> Option<(f64, f64)> {
        let first = self.methods.first()?;
        let mut e: Vec<f64> = self.of_method(first).filter_map(|s| s.head_error_mm).collect();
        if e.is_empty() {
            return None;
        }
        Some((super::metrics::mean(&e), super::metrics::median(&mut e)))
    }

    /// The per-sample rows as CSV (the same fields, vectors split into x/y/z columns).
    pub fn to_csv(&self) -> String {
        let mut out = String::from(
            "index,method,participant,session,target,glasses,fname_l,fname_r,head_x,head_y,head_z,view_x,view_y,view_z,\
gt_x,gt_y,gt_z,est_x,est_y,est_z,inter_x,inter_y,inter_z,distance_error_3d,angular_error_3d,angular_error_2d,\
hit_table_x,hit_table_y,cell,head_error_mm\n",
        );
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
        let vec3 = |v: Option<[f64; 3]>| match v {
            Some([x, y, z]) => format!("{x},{y},{z}"),
            None => ",,".into(),
        };
        for s in &self.samples {
            let fields = [
                s.index.to_string(),
                csv_field(&s.method),
                csv_field(&s.participant),
                csv_field(&s.session),
                s.target.to_string(),
                s.glasses.to_string(),
                csv_field(&s.fname_l),
                csv_field(&s.fname_r),
                vec3(s.head_point),
                vec3(Some(s.view_point)),
                vec3(s.gt_direction),
                vec3(s.est_direction),
                vec3(s.intersection_point),
                opt(s.distance_error_3d),
                opt(s.angular_error_3d),
                opt(s.angular_error_2d),
                s.hit_table.map_or(",".into(), |[x, y]| format!("{x},{y}")),
                s.cell.map_or(String::new(), |c| c.to_string()),
                opt(s.head_error_mm),
            ];
            out.push_str(&fields.join(","));
            out.push('\n');
        }
        out
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}
