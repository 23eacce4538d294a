//! `io`: the versioned JSON format of a [`TaskModel`], read and written with serde.
//!
//! ```json
//! {
//!   "format": "lfd-task-model",
//!   "version": 2,
//!   "lfd_version": "0.1.0",
//!   "dim": 2,
//!   "params": { "n_components": 4, "exclude_radius": 0.0, "n_samples": null, "seed": 0,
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
//!   "python": {...}                           // optional: lfd.TaskModel's settings (Python only)
//! }
//! ```
//! Version 2 adds the optional `pose` section ([`crate::task_pose::PoseTier`]); this build writes
//! version 2 and reads versions 1 (no `pose`) and 2, with or without `pose`.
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
    conditioning: Option<crate::condition::Conditioning>,
    /// The Python wrapper's constructor settings (written by `lfd.TaskModel.save`; Rust keeps
    /// them out of the model and ignores them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    python: Option<serde_json::Value>,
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
        python: None,
    };
    serde_json::to_string(&file)
        .map_err(|e| LfdError::Format(format!("cannot write the model: {e}")))
}

/// Reads a model from JSON. With `expect_classes`, a model whose learnt classes differ (as a
/// set) is refused.
pub fn from_json(s: &str, expect_classes: Option<&[String]>) -> Result<TaskModel> {
    let value: serde_json::Value =
        serde_json::from_str(s).map_err(|e| LfdError::Format(format!("not valid JSON ({e})")))?;
    let format = value.get("format").and_then(|v| v.as_str());
    if format != Some(MODEL_FORMAT) {
        return Err(LfdError::Format(format!(
            "not an lfd task model (expected \"format\": \"{MODEL_FORMAT}\")"
        )));
    }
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
    })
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
