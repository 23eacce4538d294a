//! `io`: the versioned JSON format of a [`TaskModel`], read and written with serde.
//!
//! ```json
//! {
//!   "format": "lfd-task-model",
//!   "version": 2,
//!   "lfd_version": "0.1.0",
//!   "dim": 2,
//!   "params": { "n_components": 5, "exclude_radius": 0.0, "n_samples": null, "seed": 0,
//!               "dmp": {...}, "mpc": {...}, "classes": null, "ioc": {...} },
//!   "mixture": { "covariance_type": "full", "weights": [...], "means": [[...]],
//!                "covariances": [[[...]]] },
//!   "nominal": [[x, y], ...],                 // T rows
//!   "nominal_cov": [[[...], [...]], ...],     // T matrices p x p
//!   "dmp": { "params": {...}, "weights": [[...]], "start": [...], "goal": [...], ... },
//!   "reward": { "Q": [...], "R_inv": [{"class": "marker", "diag": [...]}, ...] },
//!   "report": {...},                          // the IOC report (ioc::IocReport)
//!   "pose": {                                 // optional (version 2): the orientation tier
//!     "nominal": [[w, x, y, z], ...],         // T unit quaternions
//!     "nominal_cov": [[[...]], ...],          // T matrices 3 x 3 (optional)
//!     "qdmp": { "forcing": {...}, "start": [w, x, y, z], "goal": [w, x, y, z] }
//!   },
//!   "bic": [[1, -523.1], ...],                // optional: BIC(K) when n_components was "auto"
//!   "coverage": { "starts": [[...]], "goals": [[...]] },  // optional: the demos' ends
//!   "peaks": { "speed": 1.2, "accel": 9.8 }   // optional: the demos' peaks per unit duration
//! }
//! ```
//! Version 2 adds the optional `pose` section ([`crate::task_pose::PoseTier`]); this build writes
//! version 2 and reads versions 1 (no `pose`) and 2, with or without `pose`.
//!
//! **Migrations** (all of them here). Files written by the Python package before the settings
//! were kept once hold a `"python"` section: its copy of the settings is dropped (`params` is
//! the one source; `"n_components": "auto"` there becomes `params`'), its `bic`, `coverage` and
//! `peaks` move to the top-level fields, and its `pose` (the orientation tier of version 1 files
//! written before the core had it) moves to `pose`, the file becoming version 2. Fields added
//! after version 1 take their serde defaults (the behaviour of the files written before them).
//!
//! Floats are written with the shortest representation that reads back to the same bits, so a
//! saved and loaded model reproduces bit for bit. A reader refuses other formats, other
//! versions and inconsistent contents with [`LfdError::Format`].

use crate::dmp::Dmp;
use crate::error::{LfdError, Result};
use crate::gmm::GaussianMixture;
use crate::ioc::IocReport;
use crate::qdmp::QDmp;
use crate::reward::Reward;
use crate::task::StartRule;
use crate::task::{TaskModel, TaskParams};
use crate::task_pose::PoseTier;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// The `format` field of a model file.
pub const MODEL_FORMAT: &str = "lfd-task-model";
/// The `version` this build writes (it reads [`MODEL_VERSIONS`]).
pub const MODEL_VERSION: u64 = 2;
/// The versions this build reads: 1 (positions only) and 2 (the optional `pose` section).
pub const MODEL_VERSIONS: [u64; 2] = [1, 2];

/// The `pose` section (version 2).
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PoseFile {
    nominal: Vec<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    nominal_cov: Option<Vec<Vec<Vec<f64>>>>,
    qdmp: QDmp,
    /// The demos' orientation deviations (absent from files written before it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    conditioning: Option<crate::condition::Conditioning>,
}

#[derive(Serialize, Deserialize)]
struct ClassResponse {
    class: String,
    diag: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct RewardFile {
    #[serde(rename = "Q")]
    q: Vec<f64>,
    #[serde(rename = "R_inv")]
    r_inv: Vec<ClassResponse>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    format: String,
    version: u64,
    lfd_version: String,
    dim: usize,
    params: TaskParams,
    mixture: GaussianMixture,
    nominal: Vec<Vec<f64>>,
    nominal_cov: Vec<Vec<Vec<f64>>>,
    dmp: Dmp,
    reward: RewardFile,
    #[serde(deserialize_with = "stored_report")]
    report: IocReport,
    /// The orientation tier (version 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pose: Option<PoseFile>,
    /// How a new start carries the nominal (absent from files written before it was chosen at
    /// fit time: `"perturbation"`, their behaviour).
    #[serde(default)]
    start_rule: StartRule,
    /// The plans' offset bound (absent from files written before it: unbounded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    offset_bound: Option<f64>,
    /// Why the reward cannot hold the path near the nominal, if it cannot.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    hold_failure: Option<String>,
    /// The demos' deviations that condition the nominal (absent from files written before it:
    /// the DMP rule alone).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    conditioning: Option<crate::mimic::condition::Conditioning>,
    /// `BIC(K)` per candidate `K` when `n_components` was `"auto"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    bic: Option<Vec<(usize, f64)>>,
    /// The demos' first and last points (absent from files written before them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    coverage: Option<crate::task::Coverage>,
    /// The demos' peak speed and acceleration per unit duration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    peaks: Option<Peaks>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Peaks {
    speed: f64,
    accel: f64,
}

/// Moves what the `"python"` section of older files held into the core's fields (module docs);
/// the rest of it (a second copy of the settings) is dropped.
fn migrate_python_section(value: &mut serde_json::Value) -> Result<()> {
    let bad = |why: &str| {
        Err(LfdError::Format(format!(
            "corrupted `python` section: {why}"
        )))
    };
    let Some(obj) = value.as_object_mut() else {
        return Ok(());
    };
    let Some(py) = obj.remove("python") else {
        return Ok(());
    };
    let serde_json::Value::Object(mut py) = py else {
        return bad("not an object");
    };
    if let Some(old) = py.remove("pose").filter(|v| !v.is_null()) {
        let keys: Option<Vec<&String>> = old.as_object().map(|o| o.keys().collect());
        if obj.contains_key("pose")
            || keys.map(|mut k| {
                k.sort();
                k != ["nominal", "qdmp"]
            }) != Some(false)
        {
            return bad("its `pose` must be {\"nominal\", \"qdmp\"}, in a file without `pose`");
        }
        if obj.get("version").and_then(|v| v.as_u64()) == Some(1) {
            obj.insert("version".into(), 2.into());
        }
        obj.insert("pose".into(), old);
    }
    if py.get("n_components").and_then(|v| v.as_str()) == Some("auto") {
        if let Some(params) = obj.get_mut("params").and_then(|p| p.as_object_mut()) {
            params.insert("n_components".into(), "auto".into());
        }
    }
    if let Some(bic) = py.remove("bic").filter(|v| !v.is_null()) {
        let Some(m) = bic.as_object() else {
            return bad("its `bic` must be an object {K: BIC}");
        };
        let mut pairs = Vec::with_capacity(m.len());
        for (k, v) in m {
            match (k.parse::<usize>(), v.as_f64()) {
                (Ok(k), Some(b)) => pairs.push(serde_json::json!([k, b])),
                _ => return bad("its `bic` must map numbers of components to numbers"),
            }
        }
        obj.entry("bic").or_insert(pairs.into());
    }
    for key in ["coverage", "peaks"] {
        if let Some(v) = py.remove(key).filter(|v| !v.is_null()) {
            obj.entry(key).or_insert(v);
        }
    }
    Ok(())
}

/// The report in any of its stored forms ([`IocReport::from_stored`]).
fn stored_report<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<IocReport, D::Error> {
    let v = serde_json::Value::deserialize(d)?;
    IocReport::from_stored(v).map_err(serde::de::Error::custom)
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().cloned().collect()).collect()
}

fn matrix(name: &str, r: &[Vec<f64>], ncols: usize) -> Result<DMatrix<f64>> {
    if r.iter().any(|row| row.len() != ncols) {
        return Err(LfdError::Format(format!(
            "`{name}`: every row must have {ncols} values"
        )));
    }
    let flat: Vec<f64> = r.iter().flatten().cloned().collect();
    crate::error::check_finite(name, &flat)
        .map_err(|_| LfdError::Format(format!("`{name}` holds NaN or infinite values")))?;
    Ok(DMatrix::from_row_slice(r.len(), ncols, &flat))
}

/// A GMR covariance read from a file must be symmetric positive semi-definite: symmetric to
/// `1e-9` of its largest entry, no eigenvalue below `-1e-9` times the largest.
fn check_covariance(name: &str, c: &DMatrix<f64>) -> Result<()> {
    let scale = c.amax();
    let bad = |why: &str| Err(LfdError::Format(format!("`{name}`: a matrix is {why}")));
    if (c - c.transpose()).amax() > 1e-9 * scale {
        return bad("not symmetric");
    }
    let eig = c.clone().symmetric_eigen().eigenvalues;
    if eig.iter().any(|&l| l < -1e-9 * scale) {
        return bad("not positive semi-definite (a negative eigenvalue)");
    }
    Ok(())
}

/// The model as a JSON string (the format of the module docs).
pub fn to_json(model: &TaskModel) -> Result<String> {
    let file = ModelFile {
        format: MODEL_FORMAT.to_string(),
        version: MODEL_VERSION,
        lfd_version: env!("CARGO_PKG_VERSION").to_string(),
        dim: model.dim(),
        params: model.params.clone(),
        mixture: model.mixture.clone(),
        nominal: rows(&model.nominal),
        nominal_cov: model.nominal_cov.iter().map(rows).collect(),
        dmp: model.dmp.clone(),
        reward: RewardFile {
            q: model.reward.q().to_vec(),
            r_inv: model
                .reward
                .classes()
                .iter()
                .enumerate()
                .map(|(c, name)| ClassResponse {
                    class: name.clone(),
                    diag: model.reward.r_inv(c).to_vec(),
                })
                .collect(),
        },
        report: model.report.clone(),
        start_rule: model.start_rule,
        offset_bound: model.offset_bound,
        hold_failure: model.hold_failure.clone(),
        conditioning: model.conditioning.clone(),
        pose: model.pose.as_ref().map(|t| PoseFile {
            nominal: rows(&t.nominal),
            nominal_cov: t.nominal_cov.as_ref().map(|c| c.iter().map(rows).collect()),
            qdmp: t.qdmp.clone(),
            conditioning: t.conditioning.clone(),
        }),
        bic: model.bic.clone(),
        coverage: model.coverage.clone(),
        peaks: model.peaks.map(|(speed, accel)| Peaks { speed, accel }),
    };
    serde_json::to_string(&file)
        .map_err(|e| LfdError::Format(format!("cannot write the model: {e}")))
}

/// Reads a model from JSON. With `expect_classes`, a model whose learnt classes differ (as a
/// set) is refused.
pub fn from_json(s: &str, expect_classes: Option<&[String]>) -> Result<TaskModel> {
    let mut value: serde_json::Value = serde_json::from_str(s).map_err(|e| {
        let deep = e.to_string().starts_with("recursion limit");
        LfdError::Format(match deep {
            true => format!("not valid JSON (nested too deeply: {e})"),
            false => format!("not valid JSON ({e})"),
        })
    })?;
    let format = value.get("format").and_then(|v| v.as_str());
    if format != Some(MODEL_FORMAT) {
        return Err(LfdError::Format(format!(
            "not an lfd task model (expected \"format\": \"{MODEL_FORMAT}\")"
        )));
    }
    migrate_python_section(&mut value)?;
    let version = match value.get("version").and_then(|v| v.as_u64()) {
        Some(v) if MODEL_VERSIONS.contains(&v) => v,
        _ => {
            let given = match value.get("version") {
                None => "(missing)".to_string(),
                Some(v) => v.to_string(),
            };
            return Err(LfdError::Format(format!(
                "model format version {given} is not supported (this lfd reads versions 1 and 2; \
                 a newer lfd may read it)"
            )));
        }
    };
    let file: ModelFile = serde_json::from_value(value)
        .map_err(|e| LfdError::Format(format!("corrupted model file: {e}")))?;
    let p = file.dim;
    if !(p == 2 || p == 3) {
        return Err(LfdError::Format(format!("`dim` must be 2 or 3, got {p}")));
    }
    let nominal = matrix("nominal", &file.nominal, p)?;
    let t = nominal.nrows();
    if t < 2 {
        return Err(LfdError::Format("`nominal` needs at least 2 rows".into()));
    }
    if file.nominal_cov.len() != t {
        return Err(LfdError::Format(format!(
            "`nominal_cov` has {} matrices, `nominal` {t} rows",
            file.nominal_cov.len()
        )));
    }
    let nominal_cov = file
        .nominal_cov
        .iter()
        .map(|c| {
            if c.len() != p {
                return Err(LfdError::Format(format!(
                    "`nominal_cov`: every matrix must be {p} x {p}"
                )));
            }
            let m = matrix("nominal_cov", c, p)?;
            check_covariance("nominal_cov", &m)?;
            Ok(m)
        })
        .collect::<Result<Vec<_>>>()?;
    if file.mixture.dim() != p + 1 {
        return Err(LfdError::Format(format!(
            "`mixture` has dimension {}, expected 1 + dim = {}",
            file.mixture.dim(),
            p + 1
        )));
    }
    file.dmp
        .validate()
        .map_err(|e| LfdError::Format(format!("`dmp`: {e}")))?;
    if file.dmp.dim() != p {
        return Err(LfdError::Format(format!(
            "`dmp` has dimension {}, expected {p}",
            file.dmp.dim()
        )));
    }
    let reward = Reward::new(
        file.reward.q,
        file.reward
            .r_inv
            .into_iter()
            .map(|c| (c.class, c.diag))
            .collect(),
    )
    .map_err(|e| LfdError::Format(format!("`reward`: {e}")))?;
    if reward.dim() != p {
        return Err(LfdError::Format(format!(
            "`reward` has dimension {}, expected {p}",
            reward.dim()
        )));
    }
    let pose = match file.pose {
        None => None,
        Some(_) if version < 2 => {
            return Err(LfdError::Format(
                "a `pose` section needs format version 2 (the file says 1)".into(),
            ))
        }
        Some(f) => Some(pose_tier(f, t)?),
    };
    if let Some(expected) = expect_classes {
        let mut a: Vec<&String> = expected.iter().collect();
        let mut b: Vec<&String> = reward.classes().iter().collect();
        a.sort();
        b.sort();
        if a != b {
            return Err(LfdError::Format(format!(
                "the model was saved with classes {:?}, expected {:?}",
                reward.classes(),
                expected
            )));
        }
    }
    Ok(TaskModel {
        params: file.params,
        mixture: file.mixture,
        nominal,
        nominal_cov,
        dmp: file.dmp,
        reward,
        report: file.report,
        pose,
        start_rule: file.start_rule,
        offset_bound: match file.offset_bound {
            Some(b) if !(b.is_finite() && b > 0.0) => {
                return Err(LfdError::Format(format!(
                    "`offset_bound` must be positive and finite, got {b}"
                )))
            }
            b => b,
        },
        hold_failure: file.hold_failure,
        conditioning: match file.conditioning {
            Some(c) => {
                c.validate(t, p)?;
                Some(c)
            }
            None => None,
        },
        bic: file.bic,
        coverage: match file.coverage {
            Some(c) => Some(checked_coverage(c, p)?),
            None => None,
        },
        peaks: match file.peaks {
            Some(Peaks { speed, accel }) => {
                if !(speed.is_finite() && speed > 0.0 && accel.is_finite() && accel > 0.0) {
                    return Err(LfdError::Format(format!(
                        "`peaks` must be positive and finite, got {speed} and {accel}"
                    )));
                }
                Some((speed, accel))
            }
            None => None,
        },
    })
}

/// The demos' ends: as many starts as goals (at least one), `p` finite values each.
fn checked_coverage(c: crate::task::Coverage, p: usize) -> Result<crate::task::Coverage> {
    if c.starts.is_empty() || c.starts.len() != c.goals.len() {
        return Err(LfdError::Format(
            "`coverage` needs as many starts as goals, at least one".into(),
        ));
    }
    matrix("coverage.starts", &c.starts, p)?;
    matrix("coverage.goals", &c.goals, p)?;
    Ok(c)
}

/// The `pose` section of a model of `t` samples, checked as [`from_json`] checks the positions.
fn pose_tier(f: PoseFile, t: usize) -> Result<PoseTier> {
    let nominal = matrix("pose.nominal", &f.nominal, 4)?;
    let nominal_cov = match f.nominal_cov {
        None => None,
        Some(c) => Some(
            c.iter()
                .map(|m| {
                    if m.len() != 3 {
                        return Err(LfdError::Format(
                            "`pose.nominal_cov`: every matrix must be 3 x 3".into(),
                        ));
                    }
                    let m = matrix("pose.nominal_cov", m, 3)?;
                    check_covariance("pose.nominal_cov", &m)?;
                    Ok(m)
                })
                .collect::<Result<Vec<_>>>()?,
        ),
    };
    let mut tier = PoseTier {
        nominal,
        nominal_cov,
        qdmp: f.qdmp,
        conditioning: f.conditioning,
    };
    tier.validate(t)?;
    if let Some(c) = &tier.conditioning {
        c.validate(t, 3)?;
    }
    // rows off unit norm by more than 1e-12 (the checks allow 1e-6) are normalised; the others
    // kept as written, so that a saved model reads back bit for bit
    for mut r in tier.nominal.row_iter_mut() {
        let n = r.norm();
        if (n - 1.0).abs() > 1e-12 {
            r /= n;
        }
    }
    Ok(tier)
}

/// Writes the model to `path`.
pub fn save(model: &TaskModel, path: &std::path::Path) -> Result<()> {
    let s = to_json(model)?;
    std::fs::write(path, s)
        .map_err(|e| LfdError::Format(format!("cannot write {}: {e}", path.display())))
}

/// Reads a model from `path` (see [`from_json`]).
pub fn load(path: &std::path::Path, expect_classes: Option<&[String]>) -> Result<TaskModel> {
    let s = std::fs::read_to_string(path)
        .map_err(|e| LfdError::Format(format!("cannot read {}: {e}", path.display())))?;
    from_json(&s, expect_classes).map_err(|e| match e {
        LfdError::Format(m) => LfdError::Format(format!("{}: {m}", path.display())),
        e => e,
    })
}
