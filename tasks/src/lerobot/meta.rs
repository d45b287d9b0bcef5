//! Writing one LeRobot v3.0 dataset root: `data/`, `meta/episodes/`, `meta/tasks.parquet`,
//! `meta/info.json` and `meta/stats.json`.

use super::frames::{Episode, Frames, Stats};
use super::table::{self, Column};
use super::{
    CODEBASE_VERSION, DATA_FILE, EPISODES_FILE, IMAGE_KEY, LeRobotError, ROBOT_TYPE, TASKS_FILE, io,
};
use serde_json::{Map, Value, json};
use std::path::Path;

/// The LeRobot key of each low-dimensional stream, in `LOW_DIM` order (joints, commands,
/// torques, wrench, TCP, props).
pub const VECTOR_KEYS: [&str; 6] = [
    "observation.state",
    "action",
    "observation.effort",
    "observation.wrench",
    "observation.tcp",
    "observation.environment_state",
];

/// The names of each stream's dimensions, in [`VECTOR_KEYS`] order.
pub fn vector_names(prop_names: &[String]) -> [Vec<String>; 6] {
    let joints = |last: &str| {
        let mut v: Vec<String> = dpl_robots::panda::ARM_JOINTS
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.push(last.into());
        v
    };
    let tcp = ["x", "y", "z", "qw", "qx", "qy", "qz"];
    [
        joints("gripper_width"),
        joints("gripper_width"),
        joints("grip_force"),
        dpl_robots::wrist::WRENCH_NAMES
            .iter()
            .map(|s| s.to_string())
            .collect(),
        tcp.iter().map(|s| s.to_string()).collect(),
        prop_names.to_vec(),
    ]
}

/// Everything one root is written from.
#[derive(Debug)]
pub struct Root<'a> {
    /// Frames per second.
    pub fps: f64,
    /// The frames.
    pub frames: &'a Frames,
    /// The episodes' records.
    pub episodes: &'a [Episode],
    /// The task's instruction.
    pub instruction: &'a str,
    /// Names of the prop-state values.
    pub prop_names: &'a [String],
}

/// Per frame: its index in its episode, its episode, its timestamp.
type Indices = (Vec<i64>, Vec<i64>, Vec<f32>);

/// A feature's entry of `info.json` (shape `[width]`).
fn feature(dtype: &str, shape: &[usize], names: Value) -> Value {
    json!({"dtype": dtype, "shape": shape, "names": names})
}

impl Root<'_> {
    /// The `features` of `info.json`.
    fn features(&self) -> Map<String, Value> {
        let mut f = Map::new();
        if let Some((size, _)) = &self.frames.images {
            let names = json!(["height", "width", "channels"]);
            f.insert(
                IMAGE_KEY.into(),
                feature("image", &[*size, *size, 3], names),
            );
        }
        let names = vector_names(self.prop_names);
        for ((key, (width, _)), names) in VECTOR_KEYS.iter().zip(&self.frames.vectors).zip(names) {
            f.insert((*key).into(), feature("float32", &[*width], json!(names)));
        }
        for (key, dtype) in [
            ("timestamp", "float32"),
            ("frame_index", "int64"),
            ("episode_index", "int64"),
            ("index", "int64"),
            ("task_index", "int64"),
        ] {
            f.insert(key.into(), feature(dtype, &[1], Value::Null));
        }
        f
    }

    /// Writes the root at `dir`.
    pub fn write(&self, dir: &Path) -> Result<(), LeRobotError> {
        let features = self.features();
        let indices = self.indices();
        self.write_data(dir, &features, &indices)?;
        self.write_episodes(dir)?;
        write_tasks(dir, self.instruction)?;
        write_json(&dir.join("meta/info.json"), &self.info(features))?;
        write_json(&dir.join("meta/stats.json"), &self.stats(&indices))
    }

    fn info(&self, features: Map<String, Value>) -> Value {
        let mut splits = Map::new();
        let mut start = 0;
        for split in ["train", "validation"] {
            let n = self.episodes.iter().filter(|e| e.split == split).count();
            if n > 0 {
                splits.insert(split.into(), json!(format!("{start}:{}", start + n)));
            }
            start += n;
        }
        let fps = if self.fps.fract() == 0.0 {
            json!(self.fps as u64)
        } else {
            json!(self.fps)
        };
        json!({
            "codebase_version": CODEBASE_VERSION,
            "robot_type": ROBOT_TYPE,
            "total_episodes": self.episodes.len(),
            "total_frames": self.frames.len(),
            "total_tasks": 1,
            "chunks_size": 1000,
            "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 200,
            "fps": fps,
            "splits": splits,
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "video_path": Value::Null,
            "features": features,
        })
    }

    /// Frame and episode indices and timestamps of every frame.
    fn indices(&self) -> Indices {
        let mut frame = Vec::with_capacity(self.frames.len());
        let mut episode = Vec::with_capacity(self.frames.len());
        let mut time = Vec::with_capacity(self.frames.len());
        for (e, &len) in self.frames.lengths.iter().enumerate() {
            for t in 0..len {
                frame.push(t as i64);
                episode.push(e as i64);
                time.push((t as f64 / self.fps) as f32);
            }
        }
        (frame, episode, time)
    }

    fn write_data(
        &self,
        dir: &Path,
        features: &Map<String, Value>,
        (frame, episode, time): &Indices,
    ) -> Result<(), LeRobotError> {
        let mut columns: Vec<Column> = Vec::new();
        if let Some((size, raw)) = &self.frames.images {
            let path = dir.join(DATA_FILE);
            let png = raw
                .chunks_exact(size * size * 3)
                .map(|f| encode_png(f, *size, &path))
                .collect::<Result<Vec<_>, _>>()?;
            columns.push(table::images(IMAGE_KEY, &png));
        }
        for (key, (width, rows)) in VECTOR_KEYS.iter().zip(&self.frames.vectors) {
            columns.push(vector_column(key, *width, rows.clone()));
        }
        let n = frame.len() as i64;
        columns.push(table::f32s("timestamp", time.clone()));
        columns.push(table::i64s("frame_index", frame.clone()));
        columns.push(table::i64s("episode_index", episode.clone()));
        columns.push(table::i64s("index", (0..n).collect()));
        columns.push(table::i64s("task_index", vec![0; n as usize]));
        let hf = json!({"info": {"features": hf_features(features)}}).to_string();
        table::write(&dir.join(DATA_FILE), columns, vec![("huggingface", hf)])
    }

    fn write_episodes(&self, dir: &Path) -> Result<(), LeRobotError> {
        let n = self.episodes.len();
        let lengths: Vec<i64> = self.frames.lengths.iter().map(|&l| l as i64).collect();
        let to: Vec<i64> = lengths
            .iter()
            .scan(0, |end, l| {
                *end += l;
                Some(*end)
            })
            .collect();
        let from: Vec<i64> = to.iter().zip(&lengths).map(|(t, l)| t - l).collect();
        let tasks = vec![vec![self.instruction.to_string()]; n];
        let mut columns = vec![
            table::i64s("episode_index", (0..n as i64).collect()),
            table::string_lists("tasks", &tasks),
            table::i64s("length", lengths),
            table::i64s("data/chunk_index", vec![0; n]),
            table::i64s("data/file_index", vec![0; n]),
            table::i64s("dataset_from_index", from.clone()),
            table::i64s("dataset_to_index", to),
            table::i64s("meta/episodes/chunk_index", vec![0; n]),
            table::i64s("meta/episodes/file_index", vec![0; n]),
            table::strings(
                "dpl/split",
                self.episodes.iter().map(|e| e.split.into()).collect(),
            ),
            table::u64s("dpl/seed", self.episodes.iter().map(|e| e.seed).collect()),
            table::f64_lists(
                "dpl/placement",
                3,
                self.episodes.iter().flat_map(|e| e.placement).collect(),
            ),
            table::bools(
                "dpl/success",
                self.episodes.iter().map(|e| e.success).collect(),
            ),
        ];
        for (key, (width, rows)) in VECTOR_KEYS.iter().zip(&self.frames.vectors) {
            columns.extend(episode_stats(
                key,
                *width,
                rows,
                &from,
                &self.frames.lengths,
            ));
        }
        table::write(&dir.join(EPISODES_FILE), columns, Vec::new())
    }

    fn stats(&self, (frame, episode, time): &Indices) -> Value {
        let mut out = Map::new();
        if let Some((_, raw)) = &self.frames.images {
            // Per channel, in [0, 1], shaped [3, 1, 1] as LeRobot's image statistics.
            let s = Stats::of(raw, 3, 1.0 / 255.0);
            let nest = |v: &[f64]| json!(v.iter().map(|x| json!([[x]])).collect::<Vec<_>>());
            out.insert(
                IMAGE_KEY.into(),
                json!({"min": nest(&s.min), "max": nest(&s.max), "mean": nest(&s.mean),
                       "std": nest(&s.std), "count": [self.frames.len()]}),
            );
        }
        for (key, (width, rows)) in VECTOR_KEYS.iter().zip(&self.frames.vectors) {
            out.insert((*key).into(), stats_json(&Stats::of(rows, *width, 1.0)));
        }
        let index: Vec<f64> = (0..frame.len()).map(|i| i as f64).collect();
        let as_f64 = |v: &[i64]| v.iter().map(|x| *x as f64).collect::<Vec<_>>();
        let scalars = [
            ("timestamp", time.iter().map(|t| f64::from(*t)).collect()),
            ("frame_index", as_f64(frame)),
            ("episode_index", as_f64(episode)),
            ("index", index),
            ("task_index", vec![0.0; frame.len()]),
        ];
        for (key, values) in scalars {
            out.insert(key.into(), stats_json(&Stats::of(&values, 1, 1.0)));
        }
        Value::Object(out)
    }
}

/// A stream of `width` values per frame: a fixed-size list, or a plain `float32` when the
/// width is 1 (LeRobot stores shape `[1]` features as scalars).
fn vector_column(key: &str, width: usize, rows: Vec<f32>) -> Column {
    if width == 1 {
        table::f32s(key, rows)
    } else {
        table::f32_lists(key, width, rows)
    }
}

fn stats_json(s: &Stats) -> Value {
    json!({"min": s.min, "max": s.max, "mean": s.mean, "std": s.std, "count": [s.count]})
}

/// The per-episode `stats/KEY/{min,max,mean,std,count}` columns of one stream.
fn episode_stats(
    key: &str,
    width: usize,
    rows: &[f32],
    from: &[i64],
    lengths: &[usize],
) -> Vec<Column> {
    let per: Vec<Stats> = from
        .iter()
        .zip(lengths)
        .map(|(&f, &l)| {
            let f = f as usize;
            Stats::of(&rows[f * width..(f + l) * width], width, 1.0)
        })
        .collect();
    let field = |name: &str, get: fn(&Stats) -> &Vec<f64>| {
        let values = per.iter().flat_map(|s| get(s).iter().copied()).collect();
        table::f64_lists(&format!("stats/{key}/{name}"), width, values)
    };
    vec![
        field("min", |s| &s.min),
        field("max", |s| &s.max),
        field("mean", |s| &s.mean),
        field("std", |s| &s.std),
        table::i64_lists(
            &format!("stats/{key}/count"),
            1,
            per.iter().map(|s| s.count as i64).collect(),
        ),
    ]
}

/// The Hugging Face `datasets` features of the data file (its `huggingface` metadata), so
/// `datasets.load_dataset("parquet", …)` decodes the images without LeRobot.
fn hf_features(features: &Map<String, Value>) -> Value {
    let mut out = Map::new();
    for (key, f) in features {
        let dtype = f["dtype"].as_str().unwrap_or("float32");
        let width = f["shape"][0].as_u64().unwrap_or(1);
        let value = json!({"dtype": dtype, "_type": "Value"});
        let entry = match (dtype, width) {
            ("image", _) => json!({"_type": "Image"}),
            (_, 1) => value,
            _ => json!({"feature": value, "length": width, "_type": "Sequence"}),
        };
        out.insert(key.clone(), entry);
    }
    Value::Object(out)
}

/// `meta/tasks.parquet`: the one task, its instruction as the pandas index.
fn write_tasks(dir: &Path, instruction: &str) -> Result<(), LeRobotError> {
    let pandas = json!({
        "index_columns": ["task"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode",
                            "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": null},
        ],
        "creator": {"library": "dpl-testbed", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3",
    });
    let columns = vec![
        table::i64s("task_index", vec![0]),
        table::strings("task", vec![instruction.to_string()]),
    ];
    table::write(
        &dir.join(TASKS_FILE),
        columns,
        vec![("pandas", pandas.to_string())],
    )
}

fn encode_png(rgb: &[u8], size: usize, path: &Path) -> Result<Vec<u8>, LeRobotError> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(
            rgb,
            size as u32,
            size as u32,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| LeRobotError::Invalid {
            path: path.to_path_buf(),
            problem: format!("PNG encoding: {e}"),
        })?;
    Ok(out)
}

/// Writes pretty JSON at `path`, creating its directory.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), LeRobotError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let text = serde_json::to_string_pretty(value).map_err(|e| LeRobotError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    std::fs::write(path, text + "\n").map_err(io(path))
}
