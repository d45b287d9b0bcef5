//! Datasets in the LeRobotDataset v3.0 layout, which LeRobot's `LeRobotDataset` (and its
//! policies: ACT, diffusion, pi0) loads without a converter.
//!
//! ```text
//! OUT/meta/info.json                       codebase_version v3.0, fps 10, features, splits
//! OUT/meta/stats.json                      min, max, mean, std, count per feature
//! OUT/meta/tasks.parquet                   the task's instruction (pandas index), task_index
//! OUT/meta/episodes/chunk-000/file-000.parquet
//!                                          per episode: length, frame range, tasks, stats,
//!                                          dpl/{split,seed,placement,success}
//! OUT/data/chunk-000/file-000.parquet      per frame (10 Hz): observation.image (PNG in the
//!                                          image struct), observation.state, action,
//!                                          observation.effort, observation.tcp,
//!                                          observation.environment_state, timestamp,
//!                                          frame_index, episode_index, index, task_index
//! OUT/meta/dpl/{manifest,train,validation}.json
//!                                          the npy dataset's manifests (exact round trip)
//! OUT/sensor_50hz/                         a second v3.0 dataset: the same episodes at the
//!                                          sensor rate (50 Hz), without images
//! ```
//!
//! Episodes are the train split's, then the validation split's (`info.json`'s `splits`),
//! each at its true length: the npy arrays' padding is not written, and [`read`] restores
//! it. Parquet files are written uncompressed (the images are PNG already).

mod frames;
mod load;
mod meta;
mod table;

pub use frames::Rate;
pub use load::RootReport;

use crate::dataset::{
    DatasetError, Manifest, SplitArrays, SplitManifest, split_name, write_atomically,
};
use frames::Frames;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The layout version written and accepted.
pub const CODEBASE_VERSION: &str = "v3.0";
/// `robot_type` in `info.json`.
pub const ROBOT_TYPE: &str = "panda";
/// The task camera's feature.
pub const IMAGE_KEY: &str = "observation.image";
/// The sensor-rate dataset inside an export.
pub const SENSOR_DIR: &str = "sensor_50hz";
const DATA_FILE: &str = "data/chunk-000/file-000.parquet";
const EPISODES_FILE: &str = "meta/episodes/chunk-000/file-000.parquet";
const TASKS_FILE: &str = "meta/tasks.parquet";
const DPL_META: &str = "meta/dpl";

/// Errors of LeRobot datasets.
#[derive(Debug, Error)]
pub enum LeRobotError {
    /// The npy side.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// A file the layout needs is not there.
    #[error(
        "{0}: missing (a LeRobot v3.0 dataset has meta/info.json, meta/stats.json, \
         meta/tasks.parquet, meta/episodes/chunk-*/file-*.parquet and data/chunk-*/file-*.parquet)"
    )]
    Missing(PathBuf),
    /// I/O failure.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A parquet file that does not read (truncated, not parquet) or does not write.
    #[error("{path}: {source}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// The error.
        source: parquet::errors::ParquetError,
    },
    /// A JSON file that does not parse.
    #[error("{path}: invalid JSON: {message}")]
    Json {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// Contents that disagree with the layout or with each other.
    #[error("{path}: {problem}")]
    Invalid {
        /// The file or directory.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> LeRobotError + '_ {
    move |source| {
        if source.kind() == std::io::ErrorKind::NotFound {
            LeRobotError::Missing(path.to_path_buf())
        } else {
            LeRobotError::Io {
                path: path.to_path_buf(),
                source,
            }
        }
    }
}

/// Writes `splits` (as [`crate::dataset::split_arrays`] makes them) as a LeRobot dataset at
/// `out`, atomically; an existing `out` is an error unless `force`.
pub fn write(
    out: &Path,
    manifest: &Manifest,
    splits: &[SplitArrays],
    force: bool,
) -> Result<(), LeRobotError> {
    let task = crate::static_task(&manifest.task).map_err(|e| LeRobotError::Invalid {
        path: out.to_path_buf(),
        problem: e.to_string(),
    })?;
    let prop_names = splits
        .first()
        .map(|s| s.manifest.prop_names.clone())
        .unwrap_or_default();
    write_atomically(out, force, |tmp| {
        for (rate, dir, fps) in [
            (Rate::Model, tmp.to_path_buf(), manifest.model_hz),
            (Rate::Sensor, tmp.join(SENSOR_DIR), manifest.sensor_hz),
        ] {
            let (frames, episodes) = Frames::gather(splits, rate)?;
            let root = meta::Root {
                fps,
                frames: &frames,
                episodes: &episodes,
                instruction: task.instruction(),
                prop_names: &prop_names,
            };
            root.write(&dir)?;
        }
        let dpl = tmp.join(DPL_META);
        meta::write_json(&dpl.join("manifest.json"), manifest)?;
        for s in splits {
            let name = format!("{}.json", split_name(s.manifest.split));
            meta::write_json(&dpl.join(name), &s.manifest)?;
        }
        Ok(())
    })
}

/// Validates the LeRobot dataset at `dir` (and its `sensor_50hz/` dataset when there is
/// one): see [`load`](load::load) for what is checked.
pub fn check(dir: &Path) -> Result<Vec<RootReport>, LeRobotError> {
    let mut out = vec![load::load(dir)?.report];
    let sensor = dir.join(SENSOR_DIR);
    if sensor.exists() {
        out.push(load::load(&sensor)?.report);
    }
    Ok(out)
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, LeRobotError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    serde_json::from_str(&text).map_err(|e| LeRobotError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Reads an export of this testbed back into the npy dataset's manifest and splits, equal
/// to [`crate::dataset::read_dataset`] of the dataset it was exported from.
pub fn read(dir: &Path) -> Result<(Manifest, Vec<SplitArrays>), LeRobotError> {
    let manifest: Manifest = read_json(&dir.join(DPL_META).join("manifest.json"))?;
    let model = load::load(dir)?.frames;
    let sensor = load::load(&dir.join(SENSOR_DIR))?.frames;
    let mut splits = Vec::new();
    let mut first = 0;
    for name in &manifest.splits {
        let path = dir.join(DPL_META).join(format!("{name}.json"));
        let m: SplitManifest = read_json(&path)?;
        let range = first..first + m.sequences;
        let mut arrays = Vec::new();
        for (rate, frames) in [(Rate::Model, &model), (Rate::Sensor, &sensor)] {
            let part = frames
                .lengths
                .get(range.clone())
                .ok_or_else(|| LeRobotError::Invalid {
                    path: path.clone(),
                    problem: format!("{} sequences, the data holds fewer episodes", m.sequences),
                })?;
            if part != rate.lengths(&m).0 || frames.vectors.is_empty() {
                return Err(LeRobotError::Invalid {
                    path: path.clone(),
                    problem: format!(
                        "episode lengths {part:?} at {rate:?} rate disagree with the manifest"
                    ),
                });
            }
            arrays.extend(frames::split_arrays_at(
                &m,
                rate,
                &frames.slice(range.clone()),
            ));
        }
        first = range.end;
        splits.push(SplitArrays {
            manifest: m,
            arrays,
        });
    }
    Ok((manifest, splits))
}
