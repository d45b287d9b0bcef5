//! Reading and validating one LeRobot v3.0 dataset root, ours or anyone's: every metadata
//! file present and parsed, the counts of `info.json` against the tables, the episodes'
//! index ranges against the data, every feature's type and shape, every image decoded.

use super::frames::Frames;
use super::meta::VECTOR_KEYS;
use super::table::Table;
use super::{CODEBASE_VERSION, IMAGE_KEY, LeRobotError, TASKS_FILE, io, read_json};
use serde::Serialize;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// What a validated root holds.
#[derive(Debug, Clone, Serialize)]
pub struct RootReport {
    /// The root directory.
    pub root: PathBuf,
    /// Frames per second.
    pub fps: f64,
    /// Episodes.
    pub episodes: usize,
    /// Frames.
    pub frames: usize,
    /// The tasks' strings.
    pub tasks: Vec<String>,
    /// The features, by key.
    pub features: Vec<String>,
}

/// A root read and validated.
#[derive(Debug)]
pub struct Loaded {
    /// Its summary.
    pub report: RootReport,
    /// Its frames (the testbed's streams; empty for a dataset that lacks them).
    pub frames: Frames,
}

/// One feature of `info.json`.
#[derive(Debug)]
struct Feature {
    key: String,
    dtype: String,
    shape: Vec<usize>,
}

fn invalid(path: &Path, problem: String) -> LeRobotError {
    LeRobotError::Invalid {
        path: path.to_path_buf(),
        problem,
    }
}

fn count(info: &Value, key: &str, path: &Path) -> Result<usize, LeRobotError> {
    info[key]
        .as_u64()
        .map(|v| v as usize)
        .ok_or_else(|| invalid(path, format!("`{key}` is missing or not a count")))
}

/// The parquet files under `dir/sub/*/` in order (`chunk-000/file-000.parquet`, …).
fn parquet_files(dir: &Path, sub: &str) -> Result<Vec<PathBuf>, LeRobotError> {
    let base = dir.join(sub);
    let mut files = Vec::new();
    for chunk in std::fs::read_dir(&base).map_err(io(&base))? {
        let chunk = chunk.map_err(io(&base))?.path();
        if chunk.is_dir() {
            for f in std::fs::read_dir(&chunk).map_err(io(&chunk))? {
                let f = f.map_err(io(&chunk))?.path();
                if f.extension().is_some_and(|e| e == "parquet") {
                    files.push(f);
                }
            }
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(LeRobotError::Missing(
            base.join("chunk-000/file-000.parquet"),
        ));
    }
    Ok(files)
}

fn tables(dir: &Path, sub: &str) -> Result<Vec<Table>, LeRobotError> {
    parquet_files(dir, sub)?
        .iter()
        .map(|p| Table::read(p))
        .collect()
}

/// `get` of every table, concatenated.
fn column<T>(
    tables: &[Table],
    get: impl Fn(&Table) -> Result<Vec<T>, LeRobotError>,
) -> Result<Vec<T>, LeRobotError> {
    let mut out = Vec::new();
    for t in tables {
        out.extend(get(t)?);
    }
    Ok(out)
}

/// Reads and validates the root at `dir`.
pub fn load(dir: &Path) -> Result<Loaded, LeRobotError> {
    let info_path = dir.join("meta/info.json");
    let info: Value = read_json(&info_path)?;
    let version = info["codebase_version"].as_str().unwrap_or("none");
    if version != CODEBASE_VERSION {
        return Err(invalid(
            &info_path,
            format!("codebase_version {version}, expected {CODEBASE_VERSION}"),
        ));
    }
    let fps = info["fps"]
        .as_f64()
        .filter(|f| *f > 0.0)
        .ok_or_else(|| invalid(&info_path, "`fps` is missing or not positive".into()))?;
    let features = features(&info, &info_path)?;
    check_stats(dir, &features)?;
    let tasks = load_tasks(dir, count(&info, "total_tasks", &info_path)?)?;
    let lengths = load_episodes(dir, count(&info, "total_episodes", &info_path)?, &tasks)?;
    let total = count(&info, "total_frames", &info_path)?;
    let frames = load_data(dir, fps, total, lengths, &features, tasks.len())?;
    Ok(Loaded {
        report: RootReport {
            root: dir.to_path_buf(),
            fps,
            episodes: frames.lengths.len(),
            frames: total,
            tasks,
            features: features.into_iter().map(|f| f.key).collect(),
        },
        frames,
    })
}

fn features(info: &Value, path: &Path) -> Result<Vec<Feature>, LeRobotError> {
    let map = info["features"]
        .as_object()
        .ok_or_else(|| invalid(path, "`features` is missing".into()))?;
    let mut out = Vec::new();
    for (key, f) in map {
        let dtype = f["dtype"].as_str().map(String::from);
        let shape: Option<Vec<usize>> = f["shape"]
            .as_array()
            .and_then(|a| a.iter().map(|d| d.as_u64().map(|v| v as usize)).collect());
        match (dtype, shape) {
            (Some(dtype), Some(shape)) if !shape.is_empty() => out.push(Feature {
                key: key.clone(),
                dtype,
                shape,
            }),
            _ => {
                return Err(invalid(
                    path,
                    format!("feature `{key}` needs a dtype and a non-empty shape"),
                ));
            }
        }
    }
    for key in [
        "timestamp",
        "frame_index",
        "episode_index",
        "index",
        "task_index",
    ] {
        if !out.iter().any(|f| f.key == key) {
            return Err(invalid(path, format!("feature `{key}` is missing")));
        }
    }
    Ok(out)
}

fn check_stats(dir: &Path, features: &[Feature]) -> Result<(), LeRobotError> {
    let path = dir.join("meta/stats.json");
    let stats: Value = read_json(&path)?;
    for f in features.iter().filter(|f| f.dtype != "string") {
        for s in ["min", "max", "mean", "std"] {
            if stats[&f.key][s].is_null() {
                return Err(invalid(&path, format!("no `{s}` for feature `{}`", f.key)));
            }
        }
    }
    Ok(())
}

fn load_tasks(dir: &Path, total: usize) -> Result<Vec<String>, LeRobotError> {
    let path = dir.join(TASKS_FILE);
    let table = Table::read(&path)?;
    let pandas: Value = table
        .metadata("pandas")
        .and_then(|m| serde_json::from_str(m).ok())
        .unwrap_or(Value::Null);
    // The task strings are the pandas index: a named column (`task`, as we write it) or an
    // unnamed one (`__index_level_0__`, as pandas writes LeRobot's own).
    let Some(column) = pandas["index_columns"][0].as_str() else {
        return Err(invalid(
            &path,
            "the task strings must be the pandas index (`index_columns: [\"task\"]` in the \
             pandas metadata); LeRobot reads them as numbers otherwise"
                .into(),
        ));
    };
    let index = table.i64s("task_index")?;
    let tasks = table.strings(column)?;
    if tasks.len() != total {
        return Err(invalid(
            &path,
            format!(
                "meta/info.json says {total} tasks, the table has {}",
                tasks.len()
            ),
        ));
    }
    if index.iter().enumerate().any(|(i, v)| *v != i as i64) {
        return Err(invalid(
            &path,
            format!("task_index {index:?} is not 0..{total}"),
        ));
    }
    Ok(tasks)
}

/// Validates the episodes table; returns each episode's length.
fn load_episodes(dir: &Path, total: usize, tasks: &[String]) -> Result<Vec<usize>, LeRobotError> {
    let path = dir.join("meta/episodes");
    let t = tables(dir, "meta/episodes")?;
    let index = column(&t, |t| t.i64s("episode_index"))?;
    if index.len() != total {
        return Err(invalid(
            &path,
            format!(
                "meta/info.json says {total} episodes, meta/episodes/ has {}",
                index.len()
            ),
        ));
    }
    let lengths = column(&t, |t| t.i64s("length"))?;
    let from = column(&t, |t| t.i64s("dataset_from_index"))?;
    let to = column(&t, |t| t.i64s("dataset_to_index"))?;
    let names = column(&t, |t| t.string_lists("tasks"))?;
    let mut end = 0;
    for e in 0..total {
        if index[e] != e as i64
            || from[e] != end
            || to[e] - from[e] != lengths[e]
            || lengths[e] <= 0
        {
            return Err(invalid(
                &path,
                format!(
                    "episode row {e}: episode_index {}, frames {}..{} of length {} (expected \
                     episode {e} from frame {end})",
                    index[e], from[e], to[e], lengths[e]
                ),
            ));
        }
        if let Some(unknown) = names[e].iter().find(|n| !tasks.contains(n)) {
            return Err(invalid(
                &path,
                format!("episode {e}: unknown task `{unknown}`"),
            ));
        }
        end = to[e];
    }
    Ok(lengths.iter().map(|&l| l as usize).collect())
}

fn load_data(
    dir: &Path,
    fps: f64,
    total: usize,
    lengths: Vec<usize>,
    features: &[Feature],
    tasks: usize,
) -> Result<Frames, LeRobotError> {
    let path = dir.join("data");
    let t = tables(dir, "data")?;
    let rows: usize = t.iter().map(Table::rows).sum();
    let episodes_total: usize = lengths.iter().sum();
    if rows != total || episodes_total != total {
        return Err(invalid(
            &path,
            format!(
                "meta/info.json says {total} frames, data/ has {rows}, the episodes cover \
                 {episodes_total}"
            ),
        ));
    }
    check_indices(&t, &path, fps, &lengths, tasks)?;
    let mut vectors = Vec::new();
    let mut images = None;
    for f in features {
        match (f.dtype.as_str(), f.shape.as_slice()) {
            ("image", [h, w, 3]) => {
                let frames = decode_images(&t, &f.key, *h, *w)?;
                if f.key == IMAGE_KEY && h == w {
                    images = Some((*h, frames));
                }
            }
            ("image", shape) => {
                return Err(invalid(
                    &dir.join("meta/info.json"),
                    format!(
                        "image `{}` of shape {shape:?}, expected [height, width, 3]",
                        f.key
                    ),
                ));
            }
            ("float32" | "float64", [width]) => {
                let v = column(&t, |t| t.floats(&f.key, *width))?;
                if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                    return Err(invalid(
                        &path,
                        format!("`{}`: non-finite value at frame {}", f.key, i / width),
                    ));
                }
                if let Some(k) = VECTOR_KEYS.iter().position(|k| *k == f.key) {
                    vectors.push((k, (*width, v)));
                }
            }
            ("video", _) => {}
            _ => {
                if !t.iter().all(|t| t.has(&f.key)) {
                    return Err(invalid(&path, format!("column `{}` is missing", f.key)));
                }
            }
        }
    }
    vectors.sort_by_key(|(k, _)| *k);
    let complete = vectors.len() == VECTOR_KEYS.len();
    Ok(Frames {
        lengths,
        vectors: if complete {
            vectors.into_iter().map(|(_, v)| v).collect()
        } else {
            Vec::new()
        },
        images,
    })
}

/// Global, episode and frame indices, timestamps and task indices of every frame.
fn check_indices(
    t: &[Table],
    path: &Path,
    fps: f64,
    lengths: &[usize],
    tasks: usize,
) -> Result<(), LeRobotError> {
    let index = column(t, |t| t.i64s("index"))?;
    let episode = column(t, |t| t.i64s("episode_index"))?;
    let frame = column(t, |t| t.i64s("frame_index"))?;
    let time = column(t, |t| t.f32s("timestamp"))?;
    let task = column(t, |t| t.i64s("task_index"))?;
    let mut row = 0;
    for (e, &len) in lengths.iter().enumerate() {
        for f in 0..len {
            let expected_time = f as f64 / fps;
            if index[row] != row as i64 || episode[row] != e as i64 || frame[row] != f as i64 {
                return Err(invalid(
                    path,
                    format!(
                        "row {row}: index {}, episode_index {}, frame_index {}; the episodes \
                         table puts frame {f} of episode {e} there",
                        index[row], episode[row], frame[row]
                    ),
                ));
            }
            if (f64::from(time[row]) - expected_time).abs() > 1e-4 {
                return Err(invalid(
                    path,
                    format!(
                        "row {row}: timestamp {} at frame {f} and {fps} fps",
                        time[row]
                    ),
                ));
            }
            if task[row] < 0 || task[row] as usize >= tasks {
                return Err(invalid(
                    path,
                    format!("row {row}: task_index {}", task[row]),
                ));
            }
            row += 1;
        }
    }
    Ok(())
}

/// Decodes every frame of the image column `key`; each must be `h`×`w` RGB.
fn decode_images(t: &[Table], key: &str, h: usize, w: usize) -> Result<Vec<u8>, LeRobotError> {
    let mut out = Vec::new();
    let mut row = 0;
    for table in t {
        for bytes in table.image_bytes(key)? {
            let img = image::load_from_memory(&bytes).map_err(|e| {
                table.invalid(format!("`{key}` row {row}: the image does not decode: {e}"))
            })?;
            if img.color() != image::ColorType::Rgb8
                || (img.height() as usize, img.width() as usize) != (h, w)
            {
                return Err(table.invalid(format!(
                    "`{key}` row {row}: a {}×{} {:?} image, expected {h}×{w} RGB8",
                    img.height(),
                    img.width(),
                    img.color()
                )));
            }
            out.extend_from_slice(img.as_bytes());
            row += 1;
        }
    }
    Ok(out)
}
