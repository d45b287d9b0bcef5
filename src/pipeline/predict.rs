//! Open-loop predictions of a trained model on recorded sequences (like eipl's test
//! output): at every step the model sees the recorded observation and predicts the next one.
//! Written per sequence: an image strip (true next frames with the encoder's points above,
//! predicted frames with the predicted points below), an animated GIF of the same side by
//! side, and the joint predictions against the truth as a plot.

use crate::Error;
use crate::plot::{LinePlot, Series};
use dpl_model::{Checkpoint, Policy, RawObservation};
use dpl_tasks::dataset::read_split;
use dpl_tasks::placement::Split;
use image::{Rgb, RgbImage};
use std::path::Path;

/// Colours of the attention points (cycled).
pub const POINT_COLORS: [[u8; 3]; 8] = [
    [255, 0, 0],
    [0, 220, 0],
    [0, 90, 255],
    [255, 220, 0],
    [255, 0, 255],
    [0, 230, 230],
    [255, 128, 0],
    [255, 255, 255],
];

/// An `s`×`s` HWC frame scaled up `scale` times.
pub fn upscale(frame: &[u8], s: usize, scale: u32) -> RgbImage {
    let n = s as u32 * scale;
    RgbImage::from_fn(n, n, |x, y| {
        let p = ((y / scale) as usize * s + (x / scale) as usize) * 3;
        Rgb([frame[p], frame[p + 1], frame[p + 2]])
    })
}

/// Draws attention points (in [0, 1]² image coordinates) as small crosses.
pub fn draw_points(img: &mut RgbImage, points: &[[f32; 2]], hollow: bool) {
    let (w, h) = (img.width() as f32, img.height() as f32);
    for (i, p) in points.iter().enumerate() {
        let c = POINT_COLORS[i % POINT_COLORS.len()];
        let (cx, cy) = ((p[0] * (w - 1.0)) as i64, (p[1] * (h - 1.0)) as i64);
        for d in -3i64..=3 {
            for (x, y) in [(cx + d, cy), (cx, cy + d)] {
                if hollow && d == 0 {
                    continue;
                }
                if x >= 0 && y >= 0 && x < w as i64 && y < h as i64 {
                    img.put_pixel(x as u32, y as u32, Rgb(c));
                }
            }
        }
    }
}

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
    let m = &d.manifest;
    let s = m.image_size as usize;
    if s != policy.image_size() {
        return Err(Error::Run(format!(
            "the model takes {}×{} images, the dataset has {s}×{s}",
            policy.image_size(),
            policy.image_size()
        )));
    }
    std::fs::create_dir_all(out).map_err(|source| Error::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let frame = s * s * 3;
    let t_pad = m.steps;
    let mut sq_err = 0.0;
    let mut count = 0usize;
    for i in 0..m.sequences.min(limit) {
        policy.reset();
        let len = m.lengths[i];
        let mut outputs = Vec::with_capacity(len);
        for t in 0..len {
            let row = |v: &[f32]| v[(i * t_pad + t) * 8..][..8].to_vec();
            let (c, j, q) = (row(&d.commands), row(&d.joints), row(&d.torques));
            let image = &d.images[(i * t_pad + t) * frame..][..frame];
            outputs.push(policy.step(&RawObservation {
                image,
                commands: &c,
                joints: &j,
                torques: &q,
            })?);
        }
        // Strip: up to 10 columns over the sequence, true next frame above, prediction below.
        let scale = 2;
        let cols: Vec<usize> = (0..10.min(len.saturating_sub(1)))
            .map(|k| k * (len - 1) / 10.min(len - 1).max(1))
            .collect();
        let cell = s as u32 * scale;
        let mut strip = RgbImage::from_pixel(
            cell * cols.len().max(1) as u32,
            cell * 2,
            Rgb([255, 255, 255]),
        );
        let mut gif = Vec::with_capacity(len);
        for (k, &t) in cols.iter().enumerate() {
            let next = &d.images[(i * t_pad + t + 1) * frame..][..frame];
            let mut truth = upscale(next, s, scale);
            if let Some(o) = outputs.get(t + 1) {
                draw_points(&mut truth, &o.points_encoded, false);
            }
            let mut pred = upscale(&outputs[t].image, s, scale);
            draw_points(&mut pred, &outputs[t].points_predicted, true);
            image::imageops::replace(&mut strip, &truth, (k as u32 * cell) as i64, 0);
            image::imageops::replace(&mut strip, &pred, (k as u32 * cell) as i64, cell as i64);
        }
        for t in 0..len.saturating_sub(1) {
            let next = &d.images[(i * t_pad + t + 1) * frame..][..frame];
            let mut pair = RgbImage::new(cell * 2, cell);
            let mut truth = upscale(next, s, scale);
            draw_points(&mut truth, &outputs[t + 1].points_encoded, false);
            let mut pred = upscale(&outputs[t].image, s, scale);
            draw_points(&mut pred, &outputs[t].points_predicted, true);
            image::imageops::replace(&mut pair, &truth, 0, 0);
            image::imageops::replace(&mut pair, &pred, cell as i64, 0);
            gif.push(pair);
        }
        let name = format!("seq_{i:02}");
        let save = |img: &RgbImage, file: String| -> Result<(), Error> {
            Ok(dpl_sim::render::save_png(img, out.join(file))?)
        };
        save(&strip, format!("{name}_strip.png"))?;
        if !gif.is_empty() {
            let path = out.join(format!("{name}.gif"));
            dpl_sim::render::save_gif(&gif, 100, &path)?;
        }
        // Joints: predicted command for t+1 against the recorded one.
        let mut series = Vec::new();
        for j in 0..7 {
            series.push(Series {
                name: format!("j{} true", j + 1),
                points: (1..len)
                    .map(|t| (t as f64, d.commands[(i * t_pad + t) * 8 + j] as f64))
                    .collect(),
            });
            series.push(Series {
                name: format!("j{} pred", j + 1),
                points: (1..len)
                    .map(|t| (t as f64, outputs[t - 1].commands[j] as f64))
                    .collect(),
            });
        }
        // Three joints keep the plot legible.
        let plot = LinePlot {
            title: format!("{name} commands"),
            x_label: "step (10 hz)".into(),
            log_y: false,
            series: series.into_iter().take(6).collect(),
        };
        save(&plot.render(640, 400), format!("{name}_joints.png"))?;
        let norm = policy.normalization().commands.clone();
        for t in 1..len {
            let mut truth = d.commands[(i * t_pad + t) * 8..][..8].to_vec();
            dpl_model::data::normalize_rows(&mut truth, &norm);
            for (a, b) in truth.iter().zip(&outputs[t - 1].commands_normalized) {
                sq_err += ((a - b) as f64).powi(2);
                count += 1;
            }
        }
    }
    Ok(if count > 0 {
        sq_err / count as f64
    } else {
        0.0
    })
}
