//! LeRobot v3.0 exports: npy → LeRobot → back equal to the npy dataset, the validator's
//! summary, atomic and non-destructive writing, the eipl bounds files, and clear errors on
//! damaged exports.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

mod common;
use common::{copy_dir, write_demos};

use dpl_tasks::dataset::{DatasetError, read_dataset};
use dpl_tasks::lerobot::{self, LeRobotError};
use dpl_tasks::npy;
use std::path::Path;

#[test]
fn export_round_trip_check_and_damage() {
    let tmp = tempfile::tempdir().unwrap();
    let npy_dir = tmp.path().join("npy");
    // Drawer: its prop state is one value, the scalar-column case; 6 demonstrations at
    // 24 px are 5 train and 1 validation.
    write_demos(&npy_dir, "drawer", 2, 6, 24);
    let (manifest, splits) = read_dataset(&npy_dir).unwrap();
    assert_eq!(splits.len(), 2);

    // eipl's bounds file: [2, 8], the min and max rows over both splits.
    let b = npy::read(&npy_dir.join("joint_bounds.npy")).unwrap();
    assert_eq!(b.shape, vec![2, 8]);
    let v = b.to_f32();
    for k in 0..8 {
        let lo = splits.iter().map(|s| s.manifest.joint_bounds.min[k]);
        let hi = splits.iter().map(|s| s.manifest.joint_bounds.max[k]);
        assert_eq!(v[k], lo.fold(f32::INFINITY, f32::min));
        assert_eq!(v[8 + k], hi.fold(f32::NEG_INFINITY, f32::max));
    }
    assert_eq!(
        npy::read(&npy_dir.join("prop_bounds.npy")).unwrap().shape,
        vec![2, 1]
    );

    // Export, read back: the npy dataset exactly, padding restored.
    let out = tmp.path().join("lerobot");
    lerobot::write(&out, &manifest, &splits, false).unwrap();
    let (m2, s2) = lerobot::read(&out).unwrap();
    assert_eq!(m2, manifest);
    assert_eq!(s2, splits);

    // The validator's summary of both datasets.
    let reports = lerobot::check(&out).unwrap();
    assert_eq!(reports.len(), 2);
    let lengths: usize = splits.iter().flat_map(|s| &s.manifest.lengths).sum();
    let lengths50: usize = splits.iter().flat_map(|s| &s.manifest.lengths_50hz).sum();
    assert_eq!(
        (reports[0].episodes, reports[0].frames, reports[0].fps),
        (6, lengths, 10.0)
    );
    assert_eq!(
        (reports[1].episodes, reports[1].frames, reports[1].fps),
        (6, lengths50, 50.0)
    );
    assert_eq!(reports[0].tasks, vec!["Open the drawer.".to_string()]);
    assert!(reports[0].features.iter().any(|f| f == "observation.image"));
    assert!(!reports[1].features.iter().any(|f| f == "observation.image"));

    // Never overwritten without force; no temporary left behind.
    let err = lerobot::write(&out, &manifest, &splits, false).unwrap_err();
    assert!(
        matches!(err, LeRobotError::Dataset(DatasetError::Exists(_))),
        "{err}"
    );
    let leftovers = std::fs::read_dir(tmp.path())
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with('.')
        })
        .count();
    assert_eq!(leftovers, 0);

    damage(tmp.path(), &out);
    pandas_written_tasks(tmp.path(), &out);
    bad_npy_manifest(tmp.path(), &npy_dir);
}

/// Regression: an npy split manifest whose 50 Hz lengths overrun the arrays, or whose
/// per-sequence lists are short, made the export slice out of bounds (a panic); now the
/// reader names the field.
fn bad_npy_manifest(tmp: &Path, good: &Path) {
    let edited = |name: &str, key: &str, value: serde_json::Value, needle: &str| {
        let d = tmp.join(name);
        copy_dir(good, &d);
        let p = d.join("train/manifest.json");
        let mut m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        m[key] = value;
        std::fs::write(&p, m.to_string()).unwrap();
        let err = read_dataset(&d).unwrap_err().to_string();
        assert!(
            err.contains(needle) && err.contains("manifest.json"),
            "{name}: {err}"
        );
    };
    edited(
        "long-50hz",
        "lengths_50hz",
        vec![100_000; 5].into(),
        "lengths_50hz",
    );
    edited(
        "short-seeds",
        "seeds",
        vec![1].into(),
        "`seeds` has 1 entries",
    );
}

/// Regression: LeRobot's own writer (pandas) stores the task strings as an unnamed index
/// (`__index_level_0__`, `large_string`) in a snappy-compressed file; the validator refused
/// it (codec not built, index column name hard-coded). A task column that is not the index
/// is still refused.
fn pandas_written_tasks(tmp: &Path, good: &Path) {
    use arrow_array::{ArrayRef, Int64Array, LargeStringArray, RecordBatch};
    use arrow_schema::{DataType, Field, Schema};
    use std::sync::Arc;
    let write = |dir: &Path, index: &str| {
        let pandas =
            format!(r#"{{"index_columns": [{index}], "columns": [{{"name": "task_index"}}]}}"#);
        let schema = Arc::new(Schema::new_with_metadata(
            vec![
                Field::new("task_index", DataType::Int64, true),
                Field::new("__index_level_0__", DataType::LargeUtf8, true),
            ],
            std::collections::HashMap::from([("pandas".to_string(), pandas)]),
        ));
        let columns: Vec<ArrayRef> = vec![
            Arc::new(Int64Array::from(vec![0])),
            Arc::new(LargeStringArray::from(vec!["Open the drawer."])),
        ];
        let batch = RecordBatch::try_new(schema.clone(), columns).unwrap();
        let props = parquet::file::properties::WriterProperties::builder()
            .set_compression(parquet::basic::Compression::SNAPPY)
            .build();
        let file = std::fs::File::create(dir.join("meta/tasks.parquet")).unwrap();
        let mut w = parquet::arrow::ArrowWriter::try_new(file, schema, Some(props)).unwrap();
        w.write(&batch).unwrap();
        w.close().unwrap();
    };
    let d = tmp.join("pandas-tasks");
    copy_dir(good, &d);
    write(&d, r#""__index_level_0__""#);
    let reports = lerobot::check(&d).unwrap();
    assert_eq!(reports[0].tasks, vec!["Open the drawer.".to_string()]);
    write(
        &d,
        r#"{"kind": "range", "name": null, "start": 0, "stop": 1, "step": 1}"#,
    );
    let err = lerobot::check(&d).unwrap_err().to_string();
    assert!(err.contains("must be the pandas index"), "{err}");
}

/// Damaged copies of the export at `good`, each with the words its error must contain.
fn damage(tmp: &Path, good: &Path) {
    let damaged = |name: &str, f: &dyn Fn(&Path), needles: &[&str]| {
        let d = tmp.join(name);
        copy_dir(good, &d);
        f(&d);
        let err = lerobot::check(&d).unwrap_err().to_string();
        for n in needles {
            assert!(err.contains(n), "{name}: `{err}` should mention `{n}`");
        }
        assert!(lerobot::read(&d).is_err(), "{name}: read back anyway");
    };
    let data = "data/chunk-000/file-000.parquet";
    damaged(
        "truncated",
        &|d| {
            let p = d.join(data);
            let bytes = std::fs::read(&p).unwrap();
            std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
        },
        &[data],
    );
    damaged(
        "no-stats",
        &|d| std::fs::remove_file(d.join("meta/stats.json")).unwrap(),
        &["meta/stats.json", "missing"],
    );
    damaged(
        "no-tasks",
        &|d| std::fs::remove_file(d.join("meta/tasks.parquet")).unwrap(),
        &["meta/tasks.parquet", "missing"],
    );
    let edit_info = |d: &Path, key: &str, value: serde_json::Value| {
        let p = d.join("meta/info.json");
        let mut info: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        info[key] = value;
        std::fs::write(&p, info.to_string()).unwrap();
    };
    damaged(
        "episode-count",
        &|d| edit_info(d, "total_episodes", 7.into()),
        &["meta/info.json says 7 episodes", "has 6"],
    );
    damaged(
        "frame-count",
        &|d| edit_info(d, "total_frames", 3.into()),
        &["meta/info.json says 3 frames"],
    );
    damaged(
        "version",
        &|d| edit_info(d, "codebase_version", "v2.1".into()),
        &["codebase_version v2.1"],
    );
    damaged(
        "sensor-episodes",
        &|d| std::fs::remove_dir_all(d.join("sensor_50hz/meta/episodes")).unwrap(),
        &["sensor_50hz/meta/episodes", "missing"],
    );
}
