//! Open-loop predictions of a trained model on recorded sequences (like eipl's test
//! output): at every step the model sees the recorded observation and predicts the next one.
//! Written per sequence: an image strip (true next frames with the encoder's points above,
//! predicted frames with the predicted points below), an animated GIF of the same side by
//! side, and the predicted commands against the recorded ones as a plot.

use crate::Error;
use crate::run::files::create_dir;
use crate::viz::frames::{attention_view, side_by_side};
use crate::viz::plot::{LinePlot, Series};
use dpl_model::policy::PolicyOutput;
use dpl_model::{Checkpoint, Policy, RawObservation};
use dpl_tasks::dataset::{SplitData, read_split};
use dpl_tasks::placement::Split;
use image::{Rgb, RgbImage};
use std::path::Path;

/// How many times the frames are scaled up in the strips and GIFs.
const SCALE: u32 = 2;
/// Columns of a strip.
const STRIP_COLUMNS: usize = 10;
/// Joints whose commands are plotted (more make the plot illegible).
const PLOTTED_JOINTS: usize = 3;

/// Writes open-loop predictions of `checkpoint` on up to `limit` sequences of `split`.
/// Returns the mean squared error (normalised units) of the command predictions.
pub fn predict(
    checkpoint: &Checkpoint,
    data: &Path,
    split: Split,
    limit: usize,
    out: &Path,
) -> Result<f64, Error> {
    let device = dpl_model::burn::prelude::Device::default();
    let mut policy = Policy::from_checkpoint(checkpoint, &device)?;
    let d = read_split(data, split)?;
    let s = d.manifest.image_size as usize;
    if s != policy.image_size() {
        return Err(Error::Run(format!(
            "the model takes {}×{} images, the dataset has {s}×{s}",
            policy.image_size(),
            policy.image_size()
        )));
    }
    let modality = crate::run::checkpoint_modality(&checkpoint.meta.task.modality)?;
    let other = d.modality(modality);
    create_dir(out)?;
    let (mut sq_err, mut count) = (0.0, 0usize);
    for i in 0..d.manifest.sequences.min(limit) {
        let seq = Sequence {
            data: &d,
            other: &other,
            width: modality.width(),
            index: i,
        };
        let outputs = seq.run(&mut policy)?;
        let name = format!("seq_{i:02}");
        dpl_sim::render::save_png(&seq.strip(&outputs), out.join(format!("{name}_strip.png")))?;
        let gif = seq.gif_frames(&outputs);
        if !gif.is_empty() {
            dpl_sim::render::save_gif(&gif, 100, out.join(format!("{name}.gif")))?;
        }
        let plot = seq.command_plot(&outputs, &name).render(640, 400)?;
        dpl_sim::render::save_png(&plot, out.join(format!("{name}_joints.png")))?;
        let (e, n) = seq.command_error(&outputs, &policy);
        sq_err += e;
        count += n;
    }
    Ok(if count > 0 {
        sq_err / count as f64
    } else {
        0.0
    })
}

/// One recorded sequence of a split.
struct Sequence<'a> {
    data: &'a SplitData,
    /// The other modality m, `[N, T, width]`.
    other: &'a [f32],
    width: usize,
    index: usize,
}

impl Sequence<'_> {
    fn len(&self) -> usize {
        self.data.manifest.lengths[self.index]
    }

    fn side(&self) -> usize {
        self.data.manifest.image_size as usize
    }

    /// Offset of step `t` in the `[N, T, …]` arrays, in rows.
    fn row(&self, t: usize) -> usize {
        self.index * self.data.manifest.steps + t
    }

    /// The 8 values of step `t` of a `[N, T, 8]` array.
    fn values<'v>(&self, v: &'v [f32], t: usize) -> &'v [f32] {
        &v[self.row(t) * 8..][..8]
    }

    /// The recorded frame of step `t`.
    fn frame(&self, t: usize) -> &[u8] {
        let n = self.side() * self.side() * 3;
        &self.data.images[self.row(t) * n..][..n]
    }

    /// The policy's outputs at every step, observing the recording.
    fn run(&self, policy: &mut Policy) -> Result<Vec<PolicyOutput>, Error> {
        policy.reset();
        let d = self.data;
        (0..self.len())
            .map(|t| {
                Ok(policy.step(&RawObservation {
                    image: self.frame(t),
                    commands: self.values(&d.commands, t),
                    joints: self.values(&d.joints, t),
                    torques: &self.other[self.row(t) * self.width..][..self.width],
                })?)
            })
            .collect()
    }

    /// The recorded next frame of step `t` with the points encoded from it, and the
    /// predicted one with its predicted points.
    fn truth_and_prediction(&self, outputs: &[PolicyOutput], t: usize) -> (RgbImage, RgbImage) {
        let s = self.side();
        let encoded = outputs
            .get(t + 1)
            .map_or(&[][..], |o| &o.points_encoded[..]);
        let truth = attention_view(self.frame(t + 1), s, SCALE, encoded, &[]);
        let predicted = &outputs[t];
        let pred = attention_view(&predicted.image, s, SCALE, &[], &predicted.points_predicted);
        (truth, pred)
    }

    /// Up to [`STRIP_COLUMNS`] steps over the sequence: truth above, prediction below.
    fn strip(&self, outputs: &[PolicyOutput]) -> RgbImage {
        let len = self.len();
        let columns: Vec<usize> = (0..STRIP_COLUMNS.min(len.saturating_sub(1)))
            .map(|k| k * (len - 1) / STRIP_COLUMNS.min(len - 1).max(1))
            .collect();
        let cell = self.side() as u32 * SCALE;
        let mut strip = RgbImage::from_pixel(
            cell * columns.len().max(1) as u32,
            cell * 2,
            Rgb([255, 255, 255]),
        );
        for (k, &t) in columns.iter().enumerate() {
            let (truth, pred) = self.truth_and_prediction(outputs, t);
            let x = i64::from(k as u32 * cell);
            image::imageops::replace(&mut strip, &truth, x, 0);
            image::imageops::replace(&mut strip, &pred, x, i64::from(cell));
        }
        strip
    }

    /// Every step's truth beside its prediction.
    fn gif_frames(&self, outputs: &[PolicyOutput]) -> Vec<RgbImage> {
        (0..self.len().saturating_sub(1))
            .map(|t| {
                let (truth, pred) = self.truth_and_prediction(outputs, t);
                side_by_side(&truth, &pred)
            })
            .collect()
    }

    /// The predicted command for t + 1 against the recorded one, for the first joints.
    fn command_plot(&self, outputs: &[PolicyOutput], name: &str) -> LinePlot {
        let len = self.len();
        let recorded =
            |j| (1..len).map(move |t| (t as f64, self.values(&self.data.commands, t)[j] as f64));
        let predicted = |j| (1..len).map(move |t| (t as f64, outputs[t - 1].commands[j] as f64));
        let series = (0..PLOTTED_JOINTS)
            .flat_map(|j| {
                let mut recorded =
                    Series::new(format!("joint {} recorded", j + 1), recorded(j).collect());
                let mut predicted =
                    Series::new(format!("joint {} predicted", j + 1), predicted(j).collect());
                recorded.colour = Some(j);
                predicted.colour = Some(j);
                predicted.dashed = true;
                [recorded, predicted]
            })
            .collect();
        LinePlot {
            title: format!("{name}: commands, open loop"),
            x_label: "model step (10 Hz)".into(),
            y_label: "joint command (rad)".into(),
            log_y: false,
            series,
        }
    }

    /// The summed squared error (normalised units) of the command predictions and the
    /// number of values summed.
    fn command_error(&self, outputs: &[PolicyOutput], policy: &Policy) -> (f64, usize) {
        let norm = &policy.normalization().commands;
        let (mut sum, mut count) = (0.0, 0);
        for t in 1..self.len() {
            let mut truth = self.values(&self.data.commands, t).to_vec();
            dpl_model::data::normalize_rows(&mut truth, norm);
            for (a, b) in truth.iter().zip(&outputs[t - 1].commands_normalized) {
                sum += ((a - b) as f64).powi(2);
                count += 1;
            }
        }
        (sum, count)
    }
}
