//! A dataset's splits as LeRobot sees them: episodes one after another (train, then
//! validation), each at its true length (the npy arrays' padding dropped), and back.

use super::LeRobotError;
use crate::dataset::{LOW_DIM, LOW_DIM_50HZ, SplitArray, SplitArrays, SplitManifest, split_name};
use std::path::Path;

/// The two datasets a LeRobot export holds: the model rate with the task camera, and the
/// sensor rate without images (`sensor_50hz/`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rate {
    /// 10 Hz, with images.
    Model,
    /// 50 Hz, low-dimensional streams only.
    Sensor,
}

impl Rate {
    /// The npy stems of the low-dimensional arrays at this rate.
    pub fn stems(self) -> [&'static str; 6] {
        match self {
            Self::Model => LOW_DIM,
            Self::Sensor => LOW_DIM_50HZ,
        }
    }

    /// True lengths and padded length of a split at this rate.
    pub fn lengths(self, m: &SplitManifest) -> (&[usize], usize) {
        match self {
            Self::Model => (&m.lengths, m.steps),
            Self::Sensor => (&m.lengths_50hz, m.steps_50hz),
        }
    }
}

/// One episode's record beside the frames.
#[derive(Debug, Clone)]
pub struct Episode {
    /// `train` or `validation`.
    pub split: &'static str,
    /// The demonstrator's seed.
    pub seed: u64,
    /// Placement `(dx, dy, yaw)`.
    pub placement: [f64; 3],
    /// Whether the demonstration succeeded.
    pub success: bool,
    /// Frames.
    pub length: usize,
}

/// The frames of every episode, concatenated.
#[derive(Debug, Clone, Default)]
pub struct Frames {
    /// Each episode's length, in order.
    pub lengths: Vec<usize>,
    /// Per low-dimensional stream (in [`LOW_DIM`] order): its width and its rows.
    pub vectors: Vec<(usize, Vec<f32>)>,
    /// Image side and raw RGB frames (`None` at the sensor rate or without images).
    pub images: Option<(usize, Vec<u8>)>,
}

impl Frames {
    /// The frames of `splits` at `rate`, each sequence cut to its true length, and the
    /// episodes' records.
    pub fn gather(
        splits: &[SplitArrays],
        rate: Rate,
    ) -> Result<(Self, Vec<Episode>), LeRobotError> {
        let mut episodes = Vec::new();
        let mut vectors: Vec<(usize, Vec<f32>)> = Vec::new();
        let mut images: Option<(usize, Vec<u8>)> = None;
        for s in splits {
            let m = &s.manifest;
            let (lengths, steps) = rate.lengths(m);
            for (i, &length) in lengths.iter().enumerate() {
                episodes.push(Episode {
                    split: split_name(m.split),
                    seed: m.seeds[i],
                    placement: [m.placements[i].dx, m.placements[i].dy, m.placements[i].yaw],
                    success: m.success[i],
                    length,
                });
            }
            for (k, stem) in rate.stems().into_iter().enumerate() {
                let (shape, data) = s.floats(stem).ok_or_else(|| missing_array(stem))?;
                let d = shape[2];
                if vectors.len() == k {
                    vectors.push((d, Vec::new()));
                }
                for (i, &len) in lengths.iter().enumerate() {
                    vectors[k]
                        .1
                        .extend_from_slice(&data[i * steps * d..(i * steps + len) * d]);
                }
            }
            let size = m.image_size as usize;
            if rate == Rate::Model && size > 0 {
                let (_, data) = s.images().ok_or_else(|| missing_array("images"))?;
                let frame = size * size * 3;
                let (_, out) = images.get_or_insert_with(|| (size, Vec::new()));
                for (i, &len) in lengths.iter().enumerate() {
                    out.extend_from_slice(&data[i * steps * frame..(i * steps + len) * frame]);
                }
            }
        }
        let frames = Self {
            lengths: episodes.iter().map(|e| e.length).collect(),
            vectors,
            images,
        };
        Ok((frames, episodes))
    }

    /// Total frames.
    pub fn len(&self) -> usize {
        self.lengths.iter().sum()
    }

    /// The episodes `range` and their frames.
    pub fn slice(&self, range: std::ops::Range<usize>) -> Self {
        let before: usize = self.lengths[..range.start].iter().sum();
        let lengths = self.lengths[range].to_vec();
        let rows = before..before + lengths.iter().sum::<usize>();
        let cut = |v: &[u8], w: usize| v[rows.start * w..rows.end * w].to_vec();
        Self {
            vectors: self
                .vectors
                .iter()
                .map(|(w, v)| (*w, v[rows.start * w..rows.end * w].to_vec()))
                .collect(),
            images: self
                .images
                .as_ref()
                .map(|(size, v)| (*size, cut(v, size * size * 3))),
            lengths,
        }
    }
}

fn missing_array(stem: &str) -> LeRobotError {
    LeRobotError::Invalid {
        path: Path::new(stem).to_path_buf(),
        problem: "the split has no such array".into(),
    }
}

/// Pads the rows of consecutive episodes of `lengths` (of `width` values each) to `steps`
/// with each episode's last row, as the npy arrays store them.
pub fn pad<T: Copy>(rows: &[T], width: usize, lengths: &[usize], steps: usize) -> Vec<T> {
    let mut out = Vec::with_capacity(lengths.len() * steps * width);
    let mut start = 0;
    for &len in lengths {
        let episode = &rows[start * width..(start + len) * width];
        out.extend_from_slice(episode);
        if let Some(last) = episode.get(episode.len().saturating_sub(width)..) {
            for _ in len..steps {
                out.extend_from_slice(last);
            }
        }
        start += len;
    }
    out
}

/// Rebuilds a split's arrays at `rate` from `frames` (exactly the split's episodes), padded
/// to the manifest's length.
pub fn split_arrays_at(m: &SplitManifest, rate: Rate, frames: &Frames) -> Vec<SplitArray> {
    let (lengths, steps) = rate.lengths(m);
    let n = m.sequences;
    let mut out = Vec::new();
    if rate == Rate::Model {
        let (size, data) = frames
            .images
            .as_ref()
            .map_or((0, &[][..]), |(s, d)| (*s, d.as_slice()));
        out.push(SplitArray::U8 {
            name: "images",
            shape: vec![n, steps, size, size, 3],
            data: if size > 0 {
                pad(data, size * size * 3, lengths, steps)
            } else {
                Vec::new()
            },
        });
    }
    for (stem, (width, rows)) in rate.stems().into_iter().zip(&frames.vectors) {
        out.push(SplitArray::F32 {
            name: stem,
            shape: vec![n, steps, *width],
            data: pad(rows, *width, lengths, steps),
        });
    }
    out
}

/// Per-dimension statistics of `rows` (`width` values each), in f64.
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    /// Minimum.
    pub min: Vec<f64>,
    /// Maximum.
    pub max: Vec<f64>,
    /// Mean.
    pub mean: Vec<f64>,
    /// Population standard deviation.
    pub std: Vec<f64>,
    /// Rows counted.
    pub count: usize,
}

impl Stats {
    /// The statistics of `rows`, each value multiplied by `scale`.
    pub fn of<T: Copy + Into<f64>>(rows: &[T], width: usize, scale: f64) -> Self {
        let width = width.max(1);
        let count = rows.len() / width;
        let mut min = vec![f64::INFINITY; width];
        let mut max = vec![f64::NEG_INFINITY; width];
        let mut sum = vec![0.0; width];
        let mut sq = vec![0.0; width];
        for row in rows.chunks_exact(width) {
            for (k, v) in row.iter().enumerate() {
                let v = (*v).into() * scale;
                min[k] = min[k].min(v);
                max[k] = max[k].max(v);
                sum[k] += v;
                sq[k] += v * v;
            }
        }
        let n = count.max(1) as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
        let std = sq
            .iter()
            .zip(&mean)
            .map(|(q, m)| (q / n - m * m).max(0.0).sqrt())
            .collect();
        Self {
            min,
            max,
            mean,
            std,
            count,
        }
    }
}
