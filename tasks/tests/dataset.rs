//! Datasets on disk: round trip through the reader, byte-identical regeneration, atomic
//! and non-destructive writing, and clear errors on corrupted inputs.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

mod common;
use common::{copy_dir, write_demos};

use dpl_tasks::Split;
use dpl_tasks::dataset::{DatasetError, read_manifest, read_split, write_dataset};
use dpl_tasks::npy::{self, Dtype};
use std::path::Path;

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for split in ["train", "validation"] {
        let mut names: Vec<_> = std::fs::read_dir(dir.join(split))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        for n in names {
            out.push((
                format!("{split}/{n}"),
                std::fs::read(dir.join(split).join(&n)).unwrap(),
            ));
        }
    }
    out
}

#[test]
fn dataset_round_trip_determinism_and_corruption() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a");
    write_demos(&a, "picking", 4, 9, 32);

    // Round trip: shapes, dtypes, lengths, splits.
    let manifest = read_manifest(&a).unwrap();
    assert_eq!(manifest.task, "picking");
    let train = read_split(&a, Split::Train).unwrap();
    let m = &train.manifest;
    assert_eq!(m.sequences, 5);
    assert_eq!(m.lengths.len(), 5);
    assert_eq!(*m.lengths.iter().max().unwrap(), m.steps);
    assert_eq!(train.images.len(), 5 * m.steps * 32 * 32 * 3);
    assert_eq!(train.joints.len(), 5 * m.steps * 8);
    assert!(m.success.iter().all(|s| *s));
    assert!(
        m.lengths_50hz
            .iter()
            .zip(&m.lengths)
            .all(|(l50, l10)| l50.div_ceil(5) == *l10)
    );
    let validation = read_split(&a, Split::Validation).unwrap();
    assert_eq!(validation.manifest.sequences, 4);
    // Joint bounds cover the data.
    let b = &m.joint_bounds;
    for (k, v) in train.joints.iter().enumerate() {
        let d = k % 8;
        assert!(*v >= b.min[d] - 1e-6 && *v <= b.max[d] + 1e-6);
    }
    // Padding repeats the last sample.
    let short = m.lengths.iter().position(|&l| l < m.steps).unwrap();
    let row = |t: usize| &train.joints[(short * m.steps + t) * 8..(short * m.steps + t + 1) * 8];
    assert_eq!(row(m.lengths[short] - 1), row(m.steps - 1));

    // Same seed: byte-identical files. Another seed: other trajectories.
    let b_dir = tmp.path().join("b");
    write_demos(&b_dir, "picking", 4, 9, 32);
    assert_eq!(files(&a), files(&b_dir));
    let c = tmp.path().join("c");
    write_demos(&c, "picking", 5, 9, 32);
    assert_ne!(read_split(&c, Split::Train).unwrap().joints, train.joints);

    // An existing dataset is not overwritten without force, and no temporary is left.
    let err = write_dataset(&a, &manifest, &[], &[], false).unwrap_err();
    assert!(matches!(err, DatasetError::Exists(_)), "{err}");
    assert!(read_split(&a, Split::Train).is_ok());
    let leftovers: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(
        leftovers.is_empty(),
        "temporary directories left: {leftovers:?}"
    );

    corruptions(tmp.path(), &a);
}

/// Corruptions of the dataset at `a`, each on a fresh copy under `tmp`, and the message
/// each must give.
fn corruptions(tmp: &Path, a: &Path) {
    let corrupt = |name: &str, f: &dyn Fn(&Path), needles: &[&str]| {
        let d = tmp.join(name);
        copy_dir(a, &d);
        f(&d.join("train"));
        let err = read_split(&d, Split::Train).unwrap_err().to_string();
        for n in needles {
            assert!(err.contains(n), "{name}: `{err}` should mention `{n}`");
        }
    };
    corrupt(
        "truncated",
        &|d| {
            let p = d.join("joints.npy");
            let bytes = std::fs::read(&p).unwrap();
            std::fs::write(&p, &bytes[..bytes.len() - 100]).unwrap();
        },
        &["joints.npy", "truncated"],
    );
    corrupt(
        "dtype",
        &|d| {
            let a = npy::read(&d.join("torques.npy")).unwrap();
            let n: usize = a.shape.iter().product();
            npy::write(&d.join("torques.npy"), Dtype::U8, &a.shape, &vec![0u8; n]).unwrap();
        },
        &["torques.npy", "dtype U8"],
    );
    corrupt(
        "shape",
        &|d| {
            let a = npy::read(&d.join("commands.npy")).unwrap();
            let mut shape = a.shape.clone();
            shape[0] -= 1;
            let keep = a.data.len() / a.shape[0] * shape[0];
            npy::write(&d.join("commands.npy"), Dtype::F32, &shape, &a.data[..keep]).unwrap();
        },
        &["commands.npy", "does not match the manifest"],
    );
    corrupt(
        "nan",
        &|d| {
            let a = npy::read(&d.join("joints.npy")).unwrap();
            let mut v = a.to_f32();
            v[17] = f32::NAN;
            npy::write_f32(&d.join("joints.npy"), &a.shape, &v).unwrap();
        },
        &["joints.npy", "non-finite", "dimension 1"],
    );
    corrupt(
        "manifest",
        &|d| std::fs::remove_file(d.join("manifest.json")).unwrap(),
        &["manifest.json"],
    );
    corrupt(
        "garbage",
        &|d| std::fs::write(d.join("images.npy"), b"not an npy").unwrap(),
        &["images.npy", "magic"],
    );
}
