//! Figures drawn with plotters into RGB images: line charts (loss curves, predicted against
//! recorded commands) and the paper's Fig. 4, the hidden-state trajectories in the plane
//! of their first two principal components coloured by time, one panel per recurrent cell.
//! Text is set in DejaVu Sans, shipped in `assets/fonts/` with its licence and embedded in
//! the binary, so a figure looks the same on every machine.

use crate::Error;
use image::RgbImage;
use plotters::coord::Shift;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::ops::Range;

/// Colours of the series, in order (matplotlib's `tab10`).
pub const PALETTE: [[u8; 3]; 6] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
];

/// The family every figure's text is set in.
pub(crate) const FONT: &str = "sans-serif";

/// Registers the shipped font with plotters (once per process).
fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        const DEJAVU: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
        // The bytes are a valid TrueType file (a test draws text with them).
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, DEJAVU);
    });
}

/// A drawing area over an RGB buffer.
pub(crate) type Canvas<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Draws a `width` × `height` figure with `draw` on a white canvas.
pub(crate) fn figure(
    width: u32,
    height: u32,
    draw: impl FnOnce(&Canvas<'_>) -> Result<(), String>,
) -> Result<RgbImage, Error> {
    register_font();
    let mut buffer = vec![255u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (width, height)).into_drawing_area();
        draw(&root).map_err(|e| Error::Run(format!("drawing a figure: {e}")))?;
        root.present()
            .map_err(|e| Error::Run(format!("drawing a figure: {e}")))?;
    }
    RgbImage::from_raw(width, height, buffer)
        .ok_or_else(|| Error::Run("a figure's buffer has the wrong size".into()))
}

/// A plotters colour from an RGB triple.
pub(crate) fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// One line of a plot.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend name.
    pub name: String,
    /// Points (x, y); non-finite points (and, on a log axis, non-positive ones) are skipped.
    pub points: Vec<(f64, f64)>,
    /// Index into [`PALETTE`] (`None`: the series' own index).
    pub colour: Option<usize>,
    /// Drawn dashed (e.g. a prediction beside the solid recorded line of the same colour).
    pub dashed: bool,
}

impl Series {
    /// A solid line in the series' own colour.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            colour: None,
            dashed: false,
        }
    }
}

/// A line chart.
#[derive(Debug, Clone)]
pub struct LinePlot {
    /// Title at the top.
    pub title: String,
    /// X-axis label, with its unit.
    pub x_label: String,
    /// Y-axis label, with its unit.
    pub y_label: String,
    /// Logarithmic y axis (used when the positive values span more than a decade; a
    /// linear one otherwise, where a log axis would show no tick label).
    pub log_y: bool,
    /// The lines.
    pub series: Vec<Series>,
}

/// `lo..hi` widened so that it is never empty, with a 5 % margin.
fn padded(lo: f64, hi: f64) -> Range<f64> {
    let (lo, hi) = if lo.is_finite() && hi.is_finite() {
        (lo, hi)
    } else {
        (0.0, 1.0)
    };
    let span = if hi - lo > 1e-12 { hi - lo } else { 1.0 };
    (lo - 0.05 * span)..(hi + 0.05 * span)
}

/// The smallest and largest of `values`.
fn extent(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    })
}

impl LinePlot {
    fn valid(&self, s: &Series) -> Vec<(f64, f64)> {
        s.points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite() && (!self.log_y || *y > 0.0))
            .collect()
    }

    /// Renders the plot at `width` × `height` pixels.
    pub fn render(&self, width: u32, height: u32) -> Result<RgbImage, Error> {
        let points: Vec<(f64, f64)> = self.series.iter().flat_map(|s| self.valid(s)).collect();
        let (x0, x1) = extent(points.iter().map(|p| p.0));
        let (y0, y1) = extent(points.iter().map(|p| p.1));
        figure(width, height, |root| {
            root.fill(&WHITE).map_err(|e| e.to_string())?;
            let mut chart = ChartBuilder::on(root);
            chart
                .caption(&self.title, (FONT, 20))
                .margin(12)
                .x_label_area_size(44)
                .y_label_area_size(64);
            if self.log_y {
                let y = if y0.is_finite() {
                    y0..y1.max(y0 * 1.01)
                } else {
                    1e-3..1.0
                };
                let mut c = chart
                    .build_cartesian_2d(padded(x0, x1), y.log_scale())
                    .map_err(|e| e.to_string())?;
                self.draw_into(&mut c)
            } else {
                let mut c = chart
                    .build_cartesian_2d(padded(x0, x1), padded(y0, y1))
                    .map_err(|e| e.to_string())?;
                self.draw_into(&mut c)
            }
        })
    }

    fn draw_into<'a, DB: DrawingBackend + 'a, Y>(
        &self,
        chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>,
    ) -> Result<(), String>
    where
        Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
    {
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .light_line_style(RGBColor(246, 246, 246))
            .draw()
            .map_err(|e| e.to_string())?;
        for (i, s) in self.series.iter().enumerate() {
            let color = rgb(PALETTE[i % PALETTE.len()]);
            chart
                .draw_series(LineSeries::new(self.valid(s), color.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label(&s.name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
        }
        if !self.series.is_empty() {
            chart
                .configure_series_labels()
                .label_font((FONT, 13))
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(180, 180, 180))
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }
}

/// One recurrent cell's hidden-state trajectory projected onto its principal components.
#[derive(Debug, Clone)]
pub struct PcaPanel {
    /// The cell's name (`union`, `points`, …).
    pub name: String,
    /// The projection at every model step (PC1, PC2, …).
    pub points: Vec<Vec<f64>>,
    /// The fraction of the variance each component explains.
    pub explained: Vec<f64>,
}

/// A colour along viridis for `t` in [0, 1] (dark blue → green → yellow).
pub fn viridis(t: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let x = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    std::array::from_fn(|k| (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k])).round() as u8)
}

/// The paper's Fig. 4: per cell, the trajectory in the PC1–PC2 plane coloured by time
/// (viridis, start to end), its start ringed; `dt` is the model step (s).
pub fn pca_figure(title: &str, panels: &[PcaPanel], dt: f64) -> Result<RgbImage, Error> {
    let cols = panels.len().clamp(1, 3);
    let rows = panels.len().div_ceil(cols).max(1);
    let (w, h) = (340 * cols as u32, 60 + 320 * rows as u32);
    let steps = panels.iter().map(|p| p.points.len()).max().unwrap_or(0);
    let duration = steps.saturating_sub(1) as f64 * dt;
    figure(w, h, |root| {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let subtitle = format!("{title} — colour: time 0 → {duration:.1} s (viridis)");
        let (top, body) = root.split_vertically(60);
        top.titled(&subtitle, (FONT, 18))
            .map_err(|e| e.to_string())?;
        for (panel, area) in panels.iter().zip(body.split_evenly((rows, cols))) {
            pca_panel(&area, panel)?;
        }
        Ok(())
    })
}

fn pca_panel(area: &Canvas<'_>, panel: &PcaPanel) -> Result<(), String> {
    let pc = |k: usize| -> Vec<f64> {
        panel
            .points
            .iter()
            .map(|p| p.get(k).copied().unwrap_or(0.0))
            .collect()
    };
    let (xs, ys) = (pc(0), pc(1));
    let (x0, x1) = extent(xs.iter().copied());
    let (y0, y1) = extent(ys.iter().copied());
    let share = |k: usize| 100.0 * panel.explained.get(k).copied().unwrap_or(0.0);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.name, (FONT, 16))
        .margin(10)
        .x_label_area_size(38)
        .y_label_area_size(48)
        .build_cartesian_2d(padded(x0, x1), padded(y0, y1))
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(format!("PC1 ({:.0} %)", share(0)))
        .y_desc(format!("PC2 ({:.0} %)", share(1)))
        .label_style((FONT, 11))
        .axis_desc_style((FONT, 13))
        .light_line_style(RGBColor(246, 246, 246))
        .draw()
        .map_err(|e| e.to_string())?;
    let n = xs.len().max(2) - 1;
    let segments = (1..xs.len()).map(|k| {
        let c = rgb(viridis(k as f64 / n as f64));
        PathElement::new(
            vec![(xs[k - 1], ys[k - 1]), (xs[k], ys[k])],
            c.stroke_width(2),
        )
    });
    chart.draw_series(segments).map_err(|e| e.to_string())?;
    let dots = (0..xs.len()).map(|k| {
        Circle::new(
            (xs[k], ys[k]),
            2,
            rgb(viridis(k as f64 / n as f64)).filled(),
        )
    });
    chart.draw_series(dots).map_err(|e| e.to_string())?;
    if let (Some(&x), Some(&y)) = (xs.first(), ys.first()) {
        chart
            .draw_series([Circle::new((x, y), 6, BLACK.stroke_width(2))])
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(img: &RgbImage, c: [u8; 3]) -> usize {
        img.pixels().filter(|p| p.0 == c).count()
    }

    #[test]
    fn lines_land_in_the_plot_area_with_their_colour_and_text_is_drawn() {
        let plot = LinePlot {
            title: "loss".into(),
            x_label: "epoch".into(),
            y_label: "loss".into(),
            log_y: true,
            series: vec![Series::new(
                "train",
                vec![(1.0, 10.0), (2.0, 1.0), (3.0, 0.1)],
            )],
        };
        let img = plot.render(320, 240).unwrap();
        assert_eq!(img.dimensions(), (320, 240));
        assert!(count(&img, PALETTE[0]) > 100, "line pixels");
        // The title's glyphs are anti-aliased: grey pixels in the top band.
        let grey = (0..320)
            .flat_map(|x| (0..30).map(move |y| (x, y)))
            .filter(|&(x, y)| {
                let p = img.get_pixel(x, y).0;
                p[0] == p[1] && p[1] == p[2] && p[0] > 30 && p[0] < 220
            })
            .count();
        assert!(grey > 10, "no text in the title band ({grey} grey pixels)");
    }

    #[test]
    fn the_pca_figure_has_a_panel_per_cell_coloured_from_start_to_end() {
        let panel = |name: &str| PcaPanel {
            name: name.into(),
            points: (0..40)
                .map(|t| vec![t as f64, (t as f64 / 5.0).sin()])
                .collect(),
            explained: vec![0.8, 0.15],
        };
        let img = pca_figure("drawer (iii)", &[panel("union"), panel("points")], 0.1).unwrap();
        assert_eq!(img.width(), 2 * 340);
        for stop in [viridis(0.0), viridis(1.0)] {
            assert!(count(&img, stop) > 2, "{stop:?} missing");
        }
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
    }
}
