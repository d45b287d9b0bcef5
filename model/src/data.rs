//! The model's own sequence type (it learns from arrays, not from the simulation's types),
//! the per-modality normalisation stored with every checkpoint, and mini-batches with input
//! noise.

use crate::model::SequenceBatch;
use crate::normalize::Bounds;
use burn::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Errors of the data side.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum DataError {
    /// An array whose length does not match the declared shape.
    #[error("`{array}` has {got} values, expected {expected} ({shape})")]
    Shape {
        /// Which array.
        array: &'static str,
        /// Its length.
        got: usize,
        /// Expected length.
        expected: usize,
        /// The declared shape, in words.
        shape: String,
    },
    /// A sequence length outside 1..=steps.
    #[error("sequence {sequence} has length {length}, expected 1..={steps}")]
    Length {
        /// Which sequence.
        sequence: usize,
        /// Its length.
        length: usize,
        /// The padded length.
        steps: usize,
    },
    /// No sequences.
    #[error("no sequences")]
    Empty,
    /// A non-finite value.
    #[error("`{array}` holds a non-finite value at index {index}")]
    NotFinite {
        /// Which array.
        array: &'static str,
        /// Flat index.
        index: usize,
    },
    /// Normalisation bounds of the wrong size.
    #[error("bounds of `{modality}` have {got} dimensions, the data has {expected}")]
    Bounds {
        /// Which modality.
        modality: &'static str,
        /// Dimensions of the bounds.
        got: usize,
        /// Dimensions of the data.
        expected: usize,
    },
    /// A batch index past the end.
    #[error("sequence index {index} out of range (there are {len})")]
    Index {
        /// The index.
        index: usize,
        /// Number of sequences.
        len: usize,
    },
}

/// Padded sequences of one split: images `[n, t, s, s, 3]` (u8, as recorded), commands and
/// joints `[n, t, d]` and the other modality m `[n, t, m]` in raw units, with the true
/// length of each sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequences {
    image_size: usize,
    joint_dim: usize,
    other_dim: usize,
    steps: usize,
    images: Vec<u8>,
    commands: Vec<f32>,
    joints: Vec<f32>,
    torques: Vec<f32>,
    lengths: Vec<usize>,
}

/// The raw arrays of [`Sequences::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceArrays {
    /// Image side.
    pub image_size: usize,
    /// Values per joint modality (commands, joints).
    pub joint_dim: usize,
    /// Values of the other modality m (`torques`).
    pub other_dim: usize,
    /// Padded length.
    pub steps: usize,
    /// `[n, t, s, s, 3]` images.
    pub images: Vec<u8>,
    /// `[n, t, d]` commanded joints.
    pub commands: Vec<f32>,
    /// `[n, t, d]` measured joints.
    pub joints: Vec<f32>,
    /// `[n, t, m]` the other modality m: joint torques, wrench or both.
    pub torques: Vec<f32>,
    /// True lengths.
    pub lengths: Vec<usize>,
}

impl Sequences {
    /// Validates the arrays against each other.
    pub fn new(a: SequenceArrays) -> Result<Self, DataError> {
        let n = a.lengths.len();
        if n == 0 {
            return Err(DataError::Empty);
        }
        let (t, d, m, s) = (a.steps, a.joint_dim, a.other_dim, a.image_size);
        let check = |array, got: usize, expected: usize, shape: String| {
            if got == expected {
                Ok(())
            } else {
                Err(DataError::Shape {
                    array,
                    got,
                    expected,
                    shape,
                })
            }
        };
        check(
            "images",
            a.images.len(),
            n * t * s * s * 3,
            format!("[{n}, {t}, {s}, {s}, 3]"),
        )?;
        for (name, v, d) in [
            ("commands", &a.commands, d),
            ("joints", &a.joints, d),
            ("torques", &a.torques, m),
        ] {
            check(name, v.len(), n * t * d, format!("[{n}, {t}, {d}]"))?;
            if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                return Err(DataError::NotFinite { array: name, index });
            }
        }
        if let Some((sequence, &length)) = a
            .lengths
            .iter()
            .enumerate()
            .find(|&(_, &l)| l == 0 || l > t)
        {
            return Err(DataError::Length {
                sequence,
                length,
                steps: t,
            });
        }
        Ok(Self {
            image_size: s,
            joint_dim: d,
            other_dim: m,
            steps: t,
            images: a.images,
            commands: a.commands,
            joints: a.joints,
            torques: a.torques,
            lengths: a.lengths,
        })
    }

    /// Number of sequences.
    pub fn len(&self) -> usize {
        self.lengths.len()
    }

    /// Whether there are none (never true for a validated set).
    pub fn is_empty(&self) -> bool {
        self.lengths.is_empty()
    }

    /// Padded length.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Image side.
    pub fn image_size(&self) -> usize {
        self.image_size
    }

    /// Values per joint modality.
    pub fn joint_dim(&self) -> usize {
        self.joint_dim
    }

    /// Values of the other modality m.
    pub fn other_dim(&self) -> usize {
        self.other_dim
    }

    /// True lengths.
    pub fn lengths(&self) -> &[usize] {
        &self.lengths
    }

    /// Total number of valid frames.
    pub fn frames(&self) -> usize {
        self.lengths.iter().sum()
    }

    /// Normalisation bounds taken from these sequences (valid steps only).
    pub fn bounds(&self) -> Result<Normalization, DataError> {
        let take = |v: &[f32], d: usize| -> Bounds {
            let mut min = vec![f64::INFINITY; d];
            let mut max = vec![f64::NEG_INFINITY; d];
            for (i, &l) in self.lengths.iter().enumerate() {
                for s in 0..l {
                    let row = &v[(i * self.steps + s) * d..][..d];
                    for (j, &x) in row.iter().enumerate() {
                        min[j] = min[j].min(x as f64);
                        max[j] = max[j].max(x as f64);
                    }
                }
            }
            Bounds { min, max }
        };
        Ok(Normalization {
            commands: take(&self.commands, self.joint_dim),
            joints: take(&self.joints, self.joint_dim),
            torques: take(&self.torques, self.other_dim),
        })
    }

    /// Builds a mini-batch of the sequences `indices`, cut to the longest of them:
    /// `(inputs, targets)`, normalised; the inputs carry `noise` when given (targets are
    /// always clean). Images become `[b, t, 3, s, s]` in [0, 1].
    pub fn batch(
        &self,
        indices: &[usize],
        norm: &Normalization,
        noise: Option<(&NoiseConfig, &mut ChaCha8Rng)>,
        device: &Device,
    ) -> Result<(SequenceBatch, SequenceBatch), DataError> {
        norm.check(self.joint_dim, self.other_dim)?;
        if let Some(&index) = indices.iter().find(|&&i| i >= self.len()) {
            return Err(DataError::Index {
                index,
                len: self.len(),
            });
        }
        let b = indices.len();
        let t = indices.iter().map(|&i| self.lengths[i]).max().unwrap_or(1);
        let (s, d, m) = (self.image_size, self.joint_dim, self.other_dim);
        let frame = s * s * 3;
        let mut images = vec![0.0f32; b * t * frame];
        for (bi, &i) in indices.iter().enumerate() {
            for step in 0..t {
                let src = &self.images[(i * self.steps + step) * frame..][..frame];
                let dst = &mut images[(bi * t + step) * frame..][..frame];
                hwc_to_chw(src, dst);
            }
        }
        let modality = |v: &[f32], bounds: &Bounds| -> Vec<f32> {
            let d = bounds.len();
            let mut out = Vec::with_capacity(b * t * d);
            for &i in indices {
                let rows = &v[i * self.steps * d..][..t * d];
                out.extend_from_slice(rows);
            }
            normalize_rows(&mut out, bounds);
            out
        };
        let commands = modality(&self.commands, &norm.commands);
        let joints = modality(&self.joints, &norm.joints);
        let torques = modality(&self.torques, &norm.torques);
        let lengths: Vec<usize> = indices.iter().map(|&i| self.lengths[i]).collect();
        let build = |images: &[f32], c: &[f32], j: &[f32], q: &[f32]| SequenceBatch {
            images: Tensor::<1>::from_floats(images, device).reshape([b, t, 3, s, s]),
            commands: Tensor::<1>::from_floats(c, device).reshape([b, t, d]),
            joints: Tensor::<1>::from_floats(j, device).reshape([b, t, d]),
            torques: Tensor::<1>::from_floats(q, device).reshape([b, t, m]),
            lengths: lengths.clone(),
        };
        let targets = build(&images, &commands, &joints, &torques);
        let inputs = match noise {
            Some((config, rng)) if config.is_active() => {
                let mut images = images;
                let (mut c, mut j, mut q) = (commands, joints, torques);
                config.apply(&mut images, frame, &mut [&mut c, &mut j, &mut q], rng);
                build(&images, &c, &j, &q)
            }
            _ => targets.clone(),
        };
        Ok((inputs, targets))
    }
}

/// Converts one RGB frame of bytes, `[h, w, 3]`, into `[3, h, w]` values in [0, 1];
/// `dst` holds `src.len()` values.
pub fn hwc_to_chw(src: &[u8], dst: &mut [f32]) {
    let plane = src.len() / 3;
    for (p, px) in src.chunks_exact(3).enumerate() {
        for c in 0..3 {
            dst[c * plane + p] = px[c] as f32 / 255.0;
        }
    }
}

/// Normalises rows of `bounds.len()` values in place into [0.1, 0.9].
pub fn normalize_rows(values: &mut [f32], bounds: &Bounds) {
    let d = bounds.len();
    for row in values.chunks_exact_mut(d) {
        for (x, (&lo, &hi)) in row.iter_mut().zip(bounds.min.iter().zip(&bounds.max)) {
            let span = hi - lo;
            *x = if span > 0.0 {
                (Bounds::LOW + (*x as f64 - lo) / span * (Bounds::HIGH - Bounds::LOW)) as f32
            } else {
                ((Bounds::LOW + Bounds::HIGH) / 2.0) as f32
            };
        }
    }
}

/// Maps rows of normalised values back to raw units in place.
pub fn denormalize_rows(values: &mut [f32], bounds: &Bounds) {
    let d = bounds.len();
    for row in values.chunks_exact_mut(d) {
        for (x, (&lo, &hi)) in row.iter_mut().zip(bounds.min.iter().zip(&bounds.max)) {
            let span = hi - lo;
            *x = if span > 0.0 {
                (lo + (*x as f64 - Bounds::LOW) / (Bounds::HIGH - Bounds::LOW) * span) as f32
            } else {
                lo as f32
            };
        }
    }
}

/// The normalisation of every joint modality (images are scaled by 1/255).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    /// Commanded joints.
    pub commands: Bounds,
    /// Measured joints.
    pub joints: Bounds,
    /// The other modality m (joint torques, wrench or both).
    pub torques: Bounds,
}

impl Normalization {
    /// Checks that commands and joints have `dim` dimensions and the other modality `other`.
    pub fn check(&self, dim: usize, other: usize) -> Result<(), DataError> {
        for (modality, b, dim) in [
            ("commands", &self.commands, dim),
            ("joints", &self.joints, dim),
            ("torques", &self.torques, other),
        ] {
            if b.len() != dim || b.max.len() != dim {
                return Err(DataError::Bounds {
                    modality,
                    got: b.len(),
                    expected: dim,
                });
            }
        }
        Ok(())
    }
}

/// Input noise for training (on inputs only; targets stay clean).
///
/// Defaults, in normalised units: joints, commands and torques get Gaussian noise of
/// σ = `joint_noise` × 0.8 (the width of the normalised range [0.1, 0.9]); every image pixel
/// gets Gaussian noise σ = `image_noise` and every frame a uniform brightness shift within
/// ±`brightness` (eipl's tutorials use σ 0.1 × range on joints, σ 0.02 and colour jitter on
/// images). The joint noise is what makes a model look at the image: with σ 0.05 the
/// drawer models of the quick profile reproduced one mean approach whatever the placement
/// (the joint history alone identifies a demonstration in training), with eipl's 0.1 their
/// approach follows the drawer.
#[derive(Config, Debug, PartialEq)]
pub struct NoiseConfig {
    /// Joint-modality noise as a fraction of the normalised range.
    #[config(default = 0.1)]
    pub joint_noise: f64,
    /// Per-pixel Gaussian σ on images in [0, 1].
    #[config(default = 0.02)]
    pub image_noise: f64,
    /// Per-frame brightness shift bound.
    #[config(default = 0.1)]
    pub brightness: f64,
}

impl NoiseConfig {
    /// Whether any noise is on.
    pub fn is_active(&self) -> bool {
        self.joint_noise > 0.0 || self.image_noise > 0.0 || self.brightness > 0.0
    }

    fn apply(
        &self,
        images: &mut [f32],
        frame: usize,
        modalities: &mut [&mut Vec<f32>],
        rng: &mut ChaCha8Rng,
    ) {
        let joint_sigma = (self.joint_noise * (Bounds::HIGH - Bounds::LOW)) as f32;
        if joint_sigma > 0.0 {
            for m in modalities.iter_mut() {
                for x in m.iter_mut() {
                    *x += joint_sigma * gaussian(rng);
                }
            }
        }
        // Frames in parallel, each from its own stream of one seed drawn here: the same
        // values for any number of threads.
        let seed: u64 = rng.random();
        images
            .par_chunks_exact_mut(frame)
            .enumerate()
            .for_each(|(k, f)| self.apply_frame(f, &mut self::rng(seed, k as u64)));
    }

    /// The brightness shift and pixel noise of one frame.
    fn apply_frame(&self, f: &mut [f32], rng: &mut ChaCha8Rng) {
        let sigma = self.image_noise as f32;
        let bright = self.brightness as f32;
        let shift = if bright > 0.0 {
            rng.random_range(-bright..=bright)
        } else {
            0.0
        };
        for pair in f.chunks_mut(2) {
            let n = if sigma > 0.0 {
                gaussian_pair(rng).map(|n| sigma * n)
            } else {
                [0.0; 2]
            };
            for (x, n) in pair.iter_mut().zip(n) {
                *x = (*x + shift + n).clamp(0.0, 1.0);
            }
        }
    }
}

/// Two independent standard normal samples (Box–Muller, both of its outputs).
fn gaussian_pair(rng: &mut ChaCha8Rng) -> [f32; 2] {
    let u1: f32 = rng.random_range(f32::EPSILON..1.0);
    let u2: f32 = rng.random();
    let r = (-2.0 * u1.ln()).sqrt();
    let (sin, cos) = (std::f32::consts::TAU * u2).sin_cos();
    [r * cos, r * sin]
}

/// A standard normal sample.
fn gaussian(rng: &mut ChaCha8Rng) -> f32 {
    gaussian_pair(rng)[0]
}

/// A generator seeded from `seed` and a stream number (epoch, purpose…).
pub fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arrays(n: usize, t: usize) -> SequenceArrays {
        SequenceArrays {
            image_size: 4,
            joint_dim: 2,
            other_dim: 3,
            steps: t,
            images: (0..n * t * 48).map(|i| (i % 256) as u8).collect(),
            commands: (0..n * t * 2).map(|i| i as f32).collect(),
            joints: (0..n * t * 2).map(|i| -(i as f32)).collect(),
            torques: (0..n * t * 3).map(|i| (i % 5) as f32).collect(),
            lengths: vec![t; n],
        }
    }

    #[test]
    fn validation_catches_bad_arrays() {
        assert!(Sequences::new(arrays(2, 3)).is_ok());
        let mut a = arrays(2, 3);
        a.joints.pop();
        assert!(matches!(
            Sequences::new(a),
            Err(DataError::Shape {
                array: "joints",
                ..
            })
        ));
        let mut a = arrays(2, 3);
        a.lengths[1] = 4;
        assert!(matches!(
            Sequences::new(a),
            Err(DataError::Length { sequence: 1, .. })
        ));
        let mut a = arrays(2, 3);
        a.torques.truncate(2 * 3 * 2); // as wide as the joints, not the declared m = 3
        assert!(matches!(
            Sequences::new(a),
            Err(DataError::Shape {
                array: "torques",
                ..
            })
        ));
        let mut a = arrays(2, 3);
        a.torques[3] = f32::NAN;
        assert!(matches!(
            Sequences::new(a),
            Err(DataError::NotFinite { .. })
        ));
        let mut a = arrays(1, 3);
        a.lengths.clear();
        assert_eq!(Sequences::new(a), Err(DataError::Empty));
    }

    #[test]
    fn batches_are_normalised_chw_and_noise_only_on_inputs() {
        let d = Device::default();
        let mut a = arrays(3, 4);
        a.lengths = vec![2, 3, 4];
        let seqs = Sequences::new(a).unwrap();
        let norm = seqs.bounds().unwrap();
        let (inputs, targets) = seqs.batch(&[0, 1], &norm, None, &d).unwrap();
        assert_eq!(inputs.images.dims(), [2, 3, 3, 4, 4]); // cut to the longest (3)
        assert_eq!(inputs.commands.dims(), [2, 3, 2]);
        assert_eq!(inputs.torques.dims(), [2, 3, 3]); // the other modality has its own width
        assert_eq!(norm.torques.len(), 3);
        assert_eq!(targets.lengths, vec![2, 3]);
        let j: Vec<f32> = targets.commands.into_data().try_to_vec::<f32>().unwrap();
        assert!(j.iter().all(|v| (0.0999..=0.9001).contains(v)), "{j:?}");
        // Pixel (0, 0) of frame 0, channel 1 is byte 1.
        let img: Vec<f32> = targets.images.into_data().try_to_vec::<f32>().unwrap();
        assert!((img[16] - 1.0 / 255.0).abs() < 1e-7);
        let config = NoiseConfig::new();
        let mut r = rng(1, 0);
        let (noisy, clean) = seqs
            .batch(&[2], &norm, Some((&config, &mut r)), &d)
            .unwrap();
        let diff = (noisy.joints - clean.joints.clone())
            .abs()
            .max()
            .into_scalar::<f32>();
        assert!(diff > 0.0);
        let (_, again) = seqs.batch(&[2], &norm, None, &d).unwrap();
        let same = (again.joints - clean.joints)
            .abs()
            .max()
            .into_scalar::<f32>();
        assert_eq!(same, 0.0);
        assert!(seqs.batch(&[5], &norm, None, &d).is_err());
        let mut narrow = norm.clone();
        narrow.torques = norm.commands.clone();
        assert!(matches!(
            seqs.batch(&[0], &narrow, None, &d),
            Err(DataError::Bounds {
                modality: "torques",
                got: 2,
                expected: 3
            })
        ));
    }

    /// The image noise has the configured spread, the same values for any thread count,
    /// and other values for another seed.
    #[test]
    fn image_noise_is_gaussian_and_independent_of_the_thread_count() {
        let config = NoiseConfig {
            joint_noise: 0.0,
            image_noise: 0.1,
            brightness: 0.0,
        };
        let frame = 3 * 32 * 32;
        let noisy = |threads: usize, seed: u64| {
            let mut images = vec![0.5f32; 6 * frame];
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build();
            let Ok(pool) = pool else {
                panic!("thread pool");
            };
            pool.install(|| config.apply(&mut images, frame, &mut [], &mut rng(seed, 3)));
            images
        };
        let one = noisy(1, 7);
        assert_eq!(one, noisy(3, 7));
        assert_ne!(one, noisy(1, 8));
        let n = one.len() as f64;
        let mean = one.iter().map(|&v| v as f64 - 0.5).sum::<f64>() / n;
        let var = one
            .iter()
            .map(|&v| (v as f64 - 0.5 - mean).powi(2))
            .sum::<f64>()
            / n;
        assert!(mean.abs() < 0.003, "mean {mean}");
        assert!((var.sqrt() - 0.1).abs() < 0.002, "σ {}", var.sqrt());
        // Neighbouring pixels (the two outputs of one Box–Muller draw) are uncorrelated.
        let pairs = one
            .chunks(2)
            .map(|p| (p[0] as f64 - 0.5) * (p[1] as f64 - 0.5));
        let corr = pairs.sum::<f64>() / (n / 2.0) / var;
        assert!(corr.abs() < 0.05, "correlation {corr}");
    }

    #[test]
    fn normalise_round_trip() {
        let b = Bounds {
            min: vec![-1.0, 0.0],
            max: vec![1.0, 0.0],
        };
        let mut v = vec![0.5f32, 3.0, -1.0, 0.0];
        normalize_rows(&mut v, &b);
        assert!((v[0] - 0.7).abs() < 1e-6 && (v[1] - 0.5).abs() < 1e-6);
        denormalize_rows(&mut v, &b);
        assert!((v[0] - 0.5).abs() < 1e-6 && (v[2] + 1.0).abs() < 1e-6);
    }
}
