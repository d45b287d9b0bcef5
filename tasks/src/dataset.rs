//! On-disk datasets of demonstrations, readable by numpy and by eipl users.
//!
//! ```text
//! DIR/manifest.json                 task, seed, rates, generator, splits
//! DIR/{train,validation}/
//!     images.npy    u8  [N, T, H, W, 3]   task camera at the model rate (10 Hz)
//!     joints.npy    f32 [N, T, 8]          measured joints + gripper width
//!     commands.npy  f32 [N, T, 8]          commanded joints + width
//!     torques.npy   f32 [N, T, 8]          joint torques + grip force
//!     wrench.npy    f32 [N, T, 6]          wrist force/torque fx fy fz tx ty tz (hand frame)
//!     tcp.npy       f32 [N, T, 7]          TCP x y z qw qx qy qz
//!     props.npy     f32 [N, T, P]          prop state (object pose / drawer travel / door angle)
//!     *_50hz.npy                           the same low-dimensional arrays at the sensor rate
//!     manifest.json                        lengths, placements, seeds, success, bounds
//! DIR/{joint,command,torque,wrench,tcp,prop}_bounds.npy
//!                   f32 [2, D]             min row, max row over both splits (eipl's
//!                                          tutorials normalise with `joint_bounds.npy`)
//! ```
//!
//! eipl's tutorials load `data/train` and `data/test`: `validation` is their `test`
//! (`docs/datasets.md`).
//!
//! Sequences are padded to the longest with their last sample; the true lengths are in the
//! split manifest. A dataset is written into a temporary sibling directory and renamed into
//! place, so an interrupted run never leaves a half dataset under the final name.

use crate::npy::{self, Dtype, NpyError};
use crate::{Placement, Recording, Split};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Version of the generator written into manifests.
pub const GENERATOR: &str = concat!("dpl-testbed ", env!("CARGO_PKG_VERSION"));

/// Errors of datasets.
#[derive(Debug, Error)]
pub enum DatasetError {
    /// NPY failure.
    #[error(transparent)]
    Npy(#[from] NpyError),
    /// I/O failure.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A manifest that does not parse.
    #[error("{path}: invalid manifest: {message}")]
    Manifest {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The output exists already.
    #[error("{0} exists already; remove it or pass --force to replace it")]
    Exists(PathBuf),
    /// An array with a wrong dtype or shape, or inconsistent with the others.
    #[error("{path}: {problem}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// No demonstrations to write.
    #[error("no demonstrations to write for split `{0}`")]
    Empty(String),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// One demonstration to store.
#[derive(Debug, Clone)]
pub struct Demo {
    /// Where the props were.
    pub placement: Placement,
    /// The seed that scripted it.
    pub seed: u64,
    /// Whether the task succeeded.
    pub success: bool,
    /// The recording at the sensor rate.
    pub recording: Recording,
}

/// Per-dimension bounds of a modality.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    /// Minimum per dimension.
    pub min: Vec<f32>,
    /// Maximum per dimension.
    pub max: Vec<f32>,
}

/// The manifest of one split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitManifest {
    /// `train` or `validation`.
    pub split: Split,
    /// Number of sequences.
    pub sequences: usize,
    /// Padded length at the model rate.
    pub steps: usize,
    /// True lengths at the model rate.
    pub lengths: Vec<usize>,
    /// Padded length at the sensor rate.
    pub steps_50hz: usize,
    /// True lengths at the sensor rate.
    pub lengths_50hz: Vec<usize>,
    /// Placement of each sequence.
    pub placements: Vec<Placement>,
    /// Seed of each sequence.
    pub seeds: Vec<u64>,
    /// Success of each sequence.
    pub success: Vec<bool>,
    /// Image side (pixels).
    pub image_size: u32,
    /// Bounds of the measured joints.
    pub joint_bounds: Bounds,
    /// Bounds of the commanded joints.
    pub command_bounds: Bounds,
    /// Bounds of the torques.
    pub torque_bounds: Bounds,
    /// Names of the prop-state values.
    pub prop_names: Vec<String>,
}

/// The top-level manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Task name.
    pub task: String,
    /// Generation seed.
    pub seed: u64,
    /// Sensor rate (Hz).
    pub sensor_hz: f64,
    /// Model rate (Hz).
    pub model_hz: f64,
    /// Number of attention points the task uses.
    pub attention_points: usize,
    /// Generator version.
    pub generator: String,
    /// Split names present.
    pub splits: Vec<String>,
    /// The camera the images were rendered from ([`crate::camera_description`]); absent in
    /// datasets written before it was recorded and in other tools' datasets.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<String>,
    /// The adapter the images were rendered on (`name (backend, device type)`): Vulkan
    /// lavapipe and GL llvmpipe frames agree within the golden tolerance, not byte for
    /// byte. Absent in datasets written before it was recorded and in other tools' datasets.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub renderer: Option<String>,
}

fn bounds(rows: impl Iterator<Item = [f32; 8]>) -> Bounds {
    let mut min = [f32::INFINITY; 8];
    let mut max = [f32::NEG_INFINITY; 8];
    for r in rows {
        for k in 0..8 {
            min[k] = min[k].min(r[k]);
            max[k] = max[k].max(r[k]);
        }
    }
    Bounds {
        min: min.to_vec(),
        max: max.to_vec(),
    }
}

/// Pads each sequence to `steps` with its last element and flattens.
fn padded<const D: usize>(seqs: &[&Vec<[f32; D]>], steps: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(seqs.len() * steps * D);
    for s in seqs {
        for t in 0..steps {
            let row = s.get(t).or(s.last()).copied().unwrap_or([0.0; D]);
            out.extend_from_slice(&row);
        }
    }
    out
}

fn padded_props(seqs: &[&Vec<Vec<f32>>], steps: usize, width: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(seqs.len() * steps * width);
    for s in seqs {
        for t in 0..steps {
            let row = s.get(t).or(s.last());
            for k in 0..width {
                out.push(row.and_then(|r| r.get(k)).copied().unwrap_or(0.0));
            }
        }
    }
    out
}

/// File stems of the low-dimensional arrays at the model rate, in the order a split stores
/// them: measured joints, commands, torques, wrist wrench, TCP pose, prop state.
pub const LOW_DIM: [&str; 6] = ["joints", "commands", "torques", "wrench", "tcp", "props"];

/// The same arrays at the sensor rate.
pub const LOW_DIM_50HZ: [&str; 6] = [
    "joints_50hz",
    "commands_50hz",
    "torques_50hz",
    "wrench_50hz",
    "tcp_50hz",
    "props_50hz",
];

/// Stems of the dataset-level bounds files beside the splits, one per entry of [`LOW_DIM`].
pub const BOUNDS_FILES: [&str; 6] = [
    "joint_bounds",
    "command_bounds",
    "torque_bounds",
    "wrench_bounds",
    "tcp_bounds",
    "prop_bounds",
];

/// One array of a split: its file stem (`images`, `joints`, `joints_50hz`, …), shape and
/// data.
#[derive(Debug, Clone, PartialEq)]
pub enum SplitArray {
    /// `u8` data (the images).
    U8 {
        /// File stem.
        name: &'static str,
        /// Shape.
        shape: Vec<usize>,
        /// Row-major data.
        data: Vec<u8>,
    },
    /// `f32` data.
    F32 {
        /// File stem.
        name: &'static str,
        /// Shape.
        shape: Vec<usize>,
        /// Row-major data.
        data: Vec<f32>,
    },
}

/// A split in memory: exactly the arrays and the manifest [`write_dataset`] stores in the
/// split's directory.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitArrays {
    /// Its manifest (`manifest.json`).
    pub manifest: SplitManifest,
    /// Its arrays, one per `.npy` file.
    pub arrays: Vec<SplitArray>,
}

impl SplitArrays {
    /// The `f32` array stored as `name` (`joints`, `tcp_50hz`, …).
    pub fn floats(&self, name: &str) -> Option<(&[usize], &[f32])> {
        self.arrays.iter().find_map(|a| match a {
            SplitArray::F32 {
                name: n,
                shape,
                data,
            } if *n == name => Some((shape.as_slice(), data.as_slice())),
            _ => None,
        })
    }

    /// The images, `[N, T, S, S, 3]`.
    pub fn images(&self) -> Option<(&[usize], &[u8])> {
        self.arrays.iter().find_map(|a| match a {
            SplitArray::U8 { shape, data, .. } => Some((shape.as_slice(), data.as_slice())),
            SplitArray::F32 { .. } => None,
        })
    }
}

/// Splits `demos` by their placements' split into the arrays of each split present (train,
/// then validation), sampling the model rate every `factor`-th sensor sample.
pub fn demo_splits(
    demos: &[Demo],
    factor: usize,
    prop_names: &[String],
) -> Result<Vec<SplitArrays>, DatasetError> {
    let mut out = Vec::new();
    for split in [Split::Train, Split::Validation] {
        let chosen: Vec<&Demo> = demos
            .iter()
            .filter(|d| d.placement.split == split)
            .collect();
        if !chosen.is_empty() {
            out.push(split_arrays(split, &chosen, factor, prop_names)?);
        }
    }
    Ok(out)
}

/// The factor from the sensor rate to the model rate of a manifest (5 for 50 → 10 Hz).
pub fn rate_factor(manifest: &Manifest) -> usize {
    (manifest.sensor_hz / manifest.model_hz).round().max(1.0) as usize
}

/// Per-dimension bounds of the `f32` array `name` over every split, counting the first
/// `lengths` samples of each sequence (the true lengths, not the padding).
pub fn array_bounds(splits: &[SplitArrays], name: &str, sensor_rate: bool) -> Option<Bounds> {
    let mut out: Option<Bounds> = None;
    for s in splits {
        let (shape, data) = s.floats(name)?;
        let (t, d) = (shape[1], shape[2]);
        let lengths = if sensor_rate {
            &s.manifest.lengths_50hz
        } else {
            &s.manifest.lengths
        };
        let b = out.get_or_insert_with(|| Bounds {
            min: vec![f32::INFINITY; d],
            max: vec![f32::NEG_INFINITY; d],
        });
        for (i, &len) in lengths.iter().enumerate() {
            for row in data[i * t * d..(i * t + len) * d].chunks_exact(d.max(1)) {
                for (k, v) in row.iter().enumerate() {
                    b.min[k] = b.min[k].min(*v);
                    b.max[k] = b.max[k].max(*v);
                }
            }
        }
    }
    out
}

/// The arrays of one split: the recordings at the model rate (every `factor`-th sample,
/// padded with their last sample to the longest) and at the sensor rate (`_50hz`).
pub fn split_arrays(
    split: Split,
    demos: &[&Demo],
    factor: usize,
    prop_names: &[String],
) -> Result<SplitArrays, DatasetError> {
    if demos.is_empty() {
        return Err(DatasetError::Empty(split_name(split).into()));
    }
    let low: Vec<Recording> = demos
        .iter()
        .map(|d| d.recording.downsample(factor))
        .collect();
    let steps = low.iter().map(Recording::len).max().unwrap_or(0);
    let steps50 = demos.iter().map(|d| d.recording.len()).max().unwrap_or(0);
    let size = low.iter().map(|r| r.image_size).max().unwrap_or(0) as usize;
    let n = demos.len();
    // Images at the model rate, padded with the last frame.
    let frame = size * size * 3;
    let mut images = Vec::with_capacity(n * steps * frame);
    for r in &low {
        for t in 0..steps {
            let i = t.min(r.len().saturating_sub(1));
            match r.images.get(i * frame..(i + 1) * frame) {
                Some(f) => images.extend_from_slice(f),
                None => images.extend(std::iter::repeat_n(0u8, frame)),
            }
        }
    }
    let mut arrays = vec![SplitArray::U8 {
        name: "images",
        shape: vec![n, steps, size, size, 3],
        data: images,
    }];
    let p = prop_names.len();
    let rates: [(&[&'static str; 6], Vec<&Recording>, usize); 2] = [
        (&LOW_DIM, low.iter().collect(), steps),
        (
            &LOW_DIM_50HZ,
            demos.iter().map(|d| &d.recording).collect(),
            steps50,
        ),
    ];
    for (names, recs, t) in rates {
        let of = |f: fn(&Recording) -> &Vec<[f32; 8]>| -> Vec<f32> {
            padded(&recs.iter().map(|r| f(r)).collect::<Vec<_>>(), t)
        };
        let wrench: Vec<_> = recs.iter().map(|r| &r.wrench).collect();
        let tcp: Vec<_> = recs.iter().map(|r| &r.tcp).collect();
        let props: Vec<_> = recs.iter().map(|r| &r.props).collect();
        let f32s = [
            (names[0], vec![n, t, 8], of(|r| &r.joints)),
            (names[1], vec![n, t, 8], of(|r| &r.commands)),
            (names[2], vec![n, t, 8], of(|r| &r.torques)),
            (names[3], vec![n, t, 6], padded(&wrench, t)),
            (names[4], vec![n, t, 7], padded(&tcp, t)),
            (names[5], vec![n, t, p], padded_props(&props, t, p)),
        ];
        arrays.extend(f32s.into_iter().map(|(name, shape, data)| SplitArray::F32 {
            name,
            shape,
            data,
        }));
    }
    let all = || demos.iter().map(|d| &d.recording);
    let manifest = SplitManifest {
        split,
        sequences: n,
        steps,
        lengths: low.iter().map(Recording::len).collect(),
        steps_50hz: steps50,
        lengths_50hz: all().map(Recording::len).collect(),
        placements: demos.iter().map(|d| d.placement).collect(),
        seeds: demos.iter().map(|d| d.seed).collect(),
        success: demos.iter().map(|d| d.success).collect(),
        image_size: size as u32,
        joint_bounds: bounds(all().flat_map(|r| r.joints.iter().copied())),
        command_bounds: bounds(all().flat_map(|r| r.commands.iter().copied())),
        torque_bounds: bounds(all().flat_map(|r| r.torques.iter().copied())),
        prop_names: prop_names.to_vec(),
    };
    Ok(SplitArrays { manifest, arrays })
}

fn write_split(dir: &Path, arrays: &SplitArrays) -> Result<(), DatasetError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    for array in &arrays.arrays {
        match array {
            SplitArray::U8 { name, shape, data } => {
                npy::write(&dir.join(format!("{name}.npy")), Dtype::U8, shape, data)?;
            }
            SplitArray::F32 { name, shape, data } => {
                npy::write_f32(&dir.join(format!("{name}.npy")), shape, data)?;
            }
        }
    }
    write_json(&dir.join("manifest.json"), &arrays.manifest)
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), DatasetError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| DatasetError::Manifest {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    std::fs::write(path, text + "\n").map_err(io(path))
}

/// Name of a split's directory.
pub fn split_name(split: Split) -> &'static str {
    match split {
        Split::Train => "train",
        Split::Validation => "validation",
        Split::Evaluation => "evaluation",
    }
}

/// Writes demonstrations as a dataset at `out`, atomically. Demonstrations go to the split
/// of their placement. With `force` an existing `out` is replaced, otherwise it is an error
/// and nothing is touched.
pub fn write_dataset(
    out: &Path,
    manifest: &Manifest,
    demos: &[Demo],
    prop_names: &[String],
    force: bool,
) -> Result<(), DatasetError> {
    if out.exists() && !force {
        return Err(DatasetError::Exists(out.to_path_buf()));
    }
    let splits = demo_splits(demos, rate_factor(manifest), prop_names)?;
    write_splits(out, manifest, &splits, force)
}

/// Writes splits already in memory as a dataset at `out`, atomically (see
/// [`write_dataset`]), with the dataset-level bounds files beside them.
pub fn write_splits(
    out: &Path,
    manifest: &Manifest,
    splits: &[SplitArrays],
    force: bool,
) -> Result<(), DatasetError> {
    write_atomically(out, force, |tmp| {
        for arrays in splits {
            write_split(&tmp.join(split_name(arrays.manifest.split)), arrays)?;
        }
        for (file, stem) in BOUNDS_FILES.iter().zip(LOW_DIM_50HZ) {
            if let Some(b) = array_bounds(splits, stem, true) {
                let rows = [b.min, b.max].concat();
                npy::write_f32(
                    &tmp.join(format!("{file}.npy")),
                    &[2, rows.len() / 2],
                    &rows,
                )?;
            }
        }
        write_json(&tmp.join("manifest.json"), manifest)
    })
}

/// Writes a directory at `out` atomically: `fill` writes into a temporary sibling, which is
/// renamed into place when it succeeds and removed when it fails. An existing `out` is an
/// error unless `force`, in which case it is replaced only once the new one is complete.
pub fn write_atomically<E: From<DatasetError>>(
    out: &Path,
    force: bool,
    fill: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    if out.exists() && !force {
        return Err(DatasetError::Exists(out.to_path_buf()).into());
    }
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(io(parent))?;
    let file_name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "dataset".into());
    let tmp = parent.join(format!(".{file_name}.tmp-{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
    if let Err(e) = fill(&tmp) {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    if out.exists() {
        let old = parent.join(format!(".{file_name}.old-{}", std::process::id()));
        std::fs::rename(out, &old).map_err(io(out))?;
        std::fs::rename(&tmp, out).map_err(io(out))?;
        std::fs::remove_dir_all(&old).map_err(io(&old))?;
    } else {
        std::fs::rename(&tmp, out).map_err(io(out))?;
    }
    Ok(())
}

/// One split read back and validated.
#[derive(Debug, Clone)]
pub struct SplitData {
    /// Its manifest.
    pub manifest: SplitManifest,
    /// `[N, T, H, W, 3]` images.
    pub images: Vec<u8>,
    /// `[N, T, 8]` measured joints.
    pub joints: Vec<f32>,
    /// `[N, T, 8]` commands.
    pub commands: Vec<f32>,
    /// `[N, T, 8]` torques.
    pub torques: Vec<f32>,
    /// `[N, T, 6]` wrist wrenches.
    pub wrench: Vec<f32>,
    /// `[N, T, 7]` TCP poses.
    pub tcp: Vec<f32>,
    /// `[N, T, P]` prop states.
    pub props: Vec<f32>,
}

impl SplitData {
    /// The other modality m of every step, `[N, T, modality.width()]`, from the torques
    /// and the wrench (whole: [`read_split`] checked their shapes).
    pub fn modality(&self, modality: crate::Modality) -> Vec<f32> {
        let rows = self.manifest.sequences * self.manifest.steps;
        modality
            .rows(&self.torques, &self.wrench, rows)
            .unwrap_or_default()
    }
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    serde_json::from_str(&text).map_err(|e| DatasetError::Manifest {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Reads the top-level manifest of a dataset.
pub fn read_manifest(dir: &Path) -> Result<Manifest, DatasetError> {
    read_json(&dir.join("manifest.json"))
}

/// Reads the manifest of one split (sizes, lengths, placements) without its arrays.
pub fn read_split_manifest(dir: &Path, split: Split) -> Result<SplitManifest, DatasetError> {
    read_json(&dir.join(split_name(split)).join("manifest.json"))
}

/// Reads and validates one split: dtypes, shapes agreeing with each other and with the
/// manifest, lengths within the padded length, finite values.
pub fn read_split(dir: &Path, split: Split) -> Result<SplitData, DatasetError> {
    let manifest = read_split_manifest(dir, split)?;
    let dir = dir.join(split_name(split));
    let (n, t) = (manifest.sequences, manifest.steps);
    let s = manifest.image_size as usize;
    let invalid = |file: &str, problem: String| DatasetError::Invalid {
        path: dir.join(file),
        problem,
    };
    let load = |file: &str, dtype: Dtype, shape: &[usize]| -> Result<Vec<u8>, DatasetError> {
        let a = npy::read(&dir.join(file))?;
        if a.dtype != dtype {
            return Err(invalid(
                file,
                format!("dtype {:?}, expected {dtype:?}", a.dtype),
            ));
        }
        if a.shape != shape {
            return Err(invalid(
                file,
                format!(
                    "shape {:?} does not match the manifest's {shape:?} (N = {n} sequences, T = {t} steps)",
                    a.shape
                ),
            ));
        }
        Ok(a.data)
    };
    let floats = |file: &str, dims: usize| -> Result<Vec<f32>, DatasetError> {
        let bytes = load(file, Dtype::F32, &[n, t, dims])?;
        let v: Vec<f32> = bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(invalid(
                file,
                format!(
                    "non-finite value {} at sequence {}, step {}, dimension {}",
                    v[i],
                    i / (t * dims),
                    (i / dims) % t,
                    i % dims
                ),
            ));
        }
        Ok(v)
    };
    if manifest.lengths.len() != n || manifest.lengths.iter().any(|&l| l == 0 || l > t) {
        return Err(invalid(
            "manifest.json",
            format!(
                "lengths {:?} must be {n} values in 1..={t}",
                manifest.lengths
            ),
        ));
    }
    let t50 = manifest.steps_50hz;
    if manifest.lengths_50hz.len() != n || manifest.lengths_50hz.iter().any(|&l| l == 0 || l > t50)
    {
        return Err(invalid(
            "manifest.json",
            format!(
                "lengths_50hz {:?} must be {n} values in 1..={t50}",
                manifest.lengths_50hz
            ),
        ));
    }
    let per_sequence = [
        ("placements", manifest.placements.len()),
        ("seeds", manifest.seeds.len()),
        ("success", manifest.success.len()),
    ];
    if let Some((field, len)) = per_sequence.iter().find(|(_, len)| *len != n) {
        return Err(invalid(
            "manifest.json",
            format!("`{field}` has {len} entries, expected one per sequence ({n})"),
        ));
    }
    let images = load("images.npy", Dtype::U8, &[n, t, s, s, 3])?;
    let joints = floats("joints.npy", 8)?;
    let commands = floats("commands.npy", 8)?;
    let torques = floats("torques.npy", 8)?;
    let wrench = floats("wrench.npy", 6)?;
    let tcp = floats("tcp.npy", 7)?;
    let props = floats("props.npy", manifest.prop_names.len())?;
    Ok(SplitData {
        manifest,
        images,
        joints,
        commands,
        torques,
        wrench,
        tcp,
        props,
    })
}

/// Reads a whole dataset back into memory: its manifest and every split it names, each
/// validated by [`read_split`] (the model rate) and with the sensor-rate arrays beside, exactly
/// as [`split_arrays`] made them.
pub fn read_dataset(dir: &Path) -> Result<(Manifest, Vec<SplitArrays>), DatasetError> {
    let manifest = read_manifest(dir)?;
    let mut splits = Vec::new();
    for split in [Split::Train, Split::Validation] {
        if !manifest.splits.iter().any(|s| s == split_name(split)) {
            continue;
        }
        let data = read_split(dir, split)?;
        let m = data.manifest;
        let split_dir = dir.join(split_name(split));
        let (n, s) = (m.sequences, m.image_size as usize);
        let widths = [8, 8, 8, 6, 7, m.prop_names.len()];
        let low = [
            data.joints,
            data.commands,
            data.torques,
            data.wrench,
            data.tcp,
            data.props,
        ];
        let mut arrays = vec![SplitArray::U8 {
            name: "images",
            shape: vec![n, m.steps, s, s, 3],
            data: data.images,
        }];
        for ((name, width), data) in LOW_DIM.into_iter().zip(widths).zip(low) {
            let shape = vec![n, m.steps, width];
            arrays.push(SplitArray::F32 { name, shape, data });
        }
        for (name, width) in LOW_DIM_50HZ.into_iter().zip(widths) {
            let shape = vec![n, m.steps_50hz, width];
            let path = split_dir.join(format!("{name}.npy"));
            let a = npy::read(&path)?;
            if a.dtype != Dtype::F32 || a.shape != shape {
                return Err(DatasetError::Invalid {
                    path,
                    problem: format!(
                        "{:?} {:?}, expected F32 {shape:?} from the manifest",
                        a.dtype, a.shape
                    ),
                });
            }
            let data = a.to_f32();
            arrays.push(SplitArray::F32 { name, shape, data });
        }
        splits.push(SplitArrays {
            manifest: m,
            arrays,
        });
    }
    Ok((manifest, splits))
}
