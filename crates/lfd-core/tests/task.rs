//! The task model from Rust: fit, reproduce, and the JSON model format round trip.

mod common;

use lfd_core::io;
use lfd_core::reward::Obstacle;
use lfd_core::task::{Demo, TaskModel, TaskParams};
use lfd_core::LfdError;

fn demos() -> Vec<Demo> {
    common::wiggly_demos(4, 80)
}

fn fitted() -> TaskModel {
    let params = TaskParams::default().with_max_iter(5).unwrap();
    TaskModel::fit(&demos(), &params, None).unwrap()
}

#[test]
fn json_round_trip_reproduces_bit_for_bit() {
    let m = fitted();
    let obs = vec![Obstacle::new(vec![0.1, 0.012], "marker")];
    let goal = [m.goal()[0] + 0.01, m.goal()[1] - 0.01];
    let a = m.reproduce(None, Some(&goal), &obs).unwrap();
    let s = io::to_json(&m).unwrap();
    let back = io::from_json(&s, None).unwrap();
    assert_eq!(back, m);
    let b = back.reproduce(None, Some(&goal), &obs).unwrap();
    assert_eq!(a.path, b.path);
    // Writing again gives the same text.
    assert_eq!(io::to_json(&back).unwrap(), s);
}

#[test]
fn file_round_trip_and_class_check() {
    let m = fitted();
    let dir = std::env::temp_dir().join(format!("lfd-task-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.json");
    io::save(&m, &path).unwrap();
    assert_eq!(io::load(&path, Some(&["marker".to_string()])).unwrap(), m);
    let err = io::load(&path, Some(&["cup".to_string()])).unwrap_err();
    assert!(
        matches!(err, LfdError::Format(ref s) if s.contains("classes")),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn foreign_and_corrupted_files_are_refused() {
    let m = fitted();
    let s = io::to_json(&m).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&s).unwrap();
    assert_eq!(v["version"], serde_json::json!(io::MODEL_VERSION));
    v["version"] = serde_json::json!(3);
    let e = io::from_json(&v.to_string(), None).unwrap_err();
    assert!(e.to_string().contains("version 3"), "{e}");
    v["version"] = serde_json::json!(1);
    v["format"] = serde_json::json!("other");
    assert!(io::from_json(&v.to_string(), None).is_err());
    v["format"] = serde_json::json!("lfd-task-model");
    v["nominal_cov"] = serde_json::json!([]);
    let e = io::from_json(&v.to_string(), None).unwrap_err();
    assert!(e.to_string().contains("nominal_cov"), "{e}");
    assert!(io::from_json(&s[..s.len() / 2], None).is_err());
}

#[test]
fn reproduce_refuses_unknown_classes_and_bad_points() {
    let m = fitted();
    let e = m
        .reproduce(None, None, &[Obstacle::new(vec![0.1, 0.0], "cup")])
        .unwrap_err();
    assert!(e.to_string().contains("cup"), "{e}");
    assert!(m.reproduce(Some(&[0.0, 0.0, 0.0]), None, &[]).is_err());
    assert!(m.nominal_for(None, Some(&[f64::NAN, 0.0])).is_err());
    assert!(TaskModel::fit(&[], &TaskParams::default(), None).is_err());
}

#[test]
fn batch_equals_single_reproductions() {
    let m = fitted();
    let envs = vec![
        vec![Obstacle::new(vec![0.08, 0.01], "marker")],
        vec![],
        vec![
            Obstacle::new(vec![0.05, 0.0], "marker"),
            Obstacle::new(vec![0.15, 0.02], "marker"),
        ],
    ];
    let starts = vec![m.start(); 3];
    let goals = vec![m.goal(), vec![0.21, 0.01], vec![0.19, -0.01]];
    for threads in [Some(1), Some(2)] {
        let batch = m.reproduce_batch(&starts, &goals, &envs, threads).unwrap();
        for i in 0..3 {
            let one = m
                .reproduce(Some(&starts[i]), Some(&goals[i]), &envs[i])
                .unwrap();
            assert_eq!(batch[i].path, one.path);
        }
    }
}

/// A model file of format version 1 written by the lfd before the redesign (issue 11):
/// `tests/data/task_model_v1.json` of the repository (with its Python section).
const V1_FILE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/data/task_model_v1.json"
);

#[test]
fn a_version_1_model_file_loads_through_the_params_checks() {
    let path = std::path::Path::new(V1_FILE);
    let m = io::load(path, Some(&["marker".to_string()])).unwrap();
    let p = &m.params;
    assert_eq!(p.n_components(), 3);
    assert_eq!(p.exclude_radius(), 0.01);
    assert!(!p.soft_exclusion());
    assert_eq!(p.n_samples(), None);
    assert_eq!(p.mpc().horizon(), 6);
    assert_eq!(p.nominal().gmm().n_components(), 3);
    assert_eq!(m.mixture.n_components(), 3);
    // Written again (without the Python section) and read back: the same model.
    let back = io::from_json(&io::to_json(&m).unwrap(), None).unwrap();
    assert_eq!(back, m);
    // Its params go through the same setters as a builder's: a refused value is a format error.
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    v["params"]["exclude_radius"] = serde_json::json!(-1.0);
    let e = io::from_json(&v.to_string(), None).unwrap_err();
    assert!(e.to_string().contains("exclude_radius"), "{e}");
    v["params"]["exclude_radius"] = serde_json::json!(0.01);
    v["params"]["n_components"] = serde_json::json!(0);
    assert!(io::from_json(&v.to_string(), None).is_err());
}
