//! The success-versus-placement heat map of a stress run: the (scaled) placement square in
//! cells, each coloured by the fraction of its episodes that succeeded.

use super::plot::{FONT, figure, rgb};
use crate::Error;
use image::RgbImage;
use plotters::prelude::*;

/// Cells per side of the success heat map.
pub const HEATMAP_CELLS: usize = 10;

/// Colour of a success fraction: red (0) → yellow (0.5) → green (1).
pub fn success_colour(f: f64) -> [u8; 3] {
    let f = f.clamp(0.0, 1.0);
    if f < 0.5 {
        [215, (215.0 * f * 2.0) as u8, 40]
    } else {
        [(215.0 * (1.0 - f) * 2.0) as u8, 190, 40]
    }
}

/// What a heat map shows.
#[derive(Debug, Clone)]
pub struct Heatmap<'a> {
    /// Title (task and totals).
    pub title: String,
    /// Half the side of the drawn square (m): the training square's half side × the
    /// stress run's range scale.
    pub half_side: f64,
    /// Half the side of the training square (m), outlined when smaller than the square.
    pub training_half_side: f64,
    /// Every episode: its offset (dx, dy in m) and whether it succeeded.
    pub episodes: &'a [([f64; 2], bool)],
}

/// The counts per cell, row-major from −dy: (episodes, successes).
pub fn cell_counts(map: &Heatmap<'_>) -> Vec<(usize, usize)> {
    let n = HEATMAP_CELLS;
    let h = map.half_side.max(1e-9);
    let mut cells = vec![(0usize, 0usize); n * n];
    let cell = |v: f64| (((v + h) / (2.0 * h) * n as f64).floor().max(0.0) as usize).min(n - 1);
    for ([dx, dy], ok) in map.episodes {
        let c = &mut cells[cell(*dy) * n + cell(*dx)];
        c.0 += 1;
        c.1 += usize::from(*ok);
    }
    cells
}

/// Draws the heat map: offsets in mm on the axes, grey cells without an episode, the
/// training square outlined in black when the run went beyond it.
pub fn heatmap(map: &Heatmap<'_>) -> Result<RgbImage, Error> {
    let n = HEATMAP_CELLS;
    let h = map.half_side.max(1e-9) * 1e3;
    let cells = cell_counts(map);
    figure(420, 420, |root| {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(root)
            .caption(&map.title, (FONT, 18))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(54)
            .build_cartesian_2d(-h..h, -h..h)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("dx (mm)")
            .y_desc("dy (mm)")
            .label_style((FONT, 12))
            .axis_desc_style((FONT, 14))
            .draw()
            .map_err(|e| e.to_string())?;
        let step = 2.0 * h / n as f64;
        let squares = cells.iter().enumerate().map(|(i, &(count, ok))| {
            let (cx, cy) = ((i % n) as f64, (i / n) as f64);
            let colour = if count == 0 {
                [200; 3]
            } else {
                success_colour(ok as f64 / count as f64)
            };
            let a = (-h + cx * step, -h + cy * step);
            let b = (a.0 + step * 0.96, a.1 + step * 0.96);
            Rectangle::new([a, b], rgb(colour).filled())
        });
        chart.draw_series(squares).map_err(|e| e.to_string())?;
        let t = map.training_half_side * 1e3;
        if t < h * 0.999 {
            let outline = vec![(-t, -t), (t, -t), (t, t), (-t, t), (-t, -t)];
            chart
                .draw_series([PathElement::new(outline, BLACK.stroke_width(2))])
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_run_from_red_to_green() {
        assert_eq!(success_colour(0.0), [215, 0, 40]);
        assert_eq!(success_colour(1.0)[0], 0);
        assert!(success_colour(0.5)[1] >= 190);
    }

    #[test]
    fn episodes_fall_into_the_cell_of_their_offset() {
        let episodes = [
            ([-0.04, -0.04], true),
            ([0.039, 0.039], false),
            ([0.039, 0.038], true),
        ];
        let map = Heatmap {
            title: "drawer 2/3".into(),
            half_side: 0.04,
            training_half_side: 0.04,
            episodes: &episodes,
        };
        let cells = cell_counts(&map);
        assert_eq!(cells[0], (1, 1), "the −dx −dy corner");
        assert_eq!(
            cells[HEATMAP_CELLS * HEATMAP_CELLS - 1],
            (2, 1),
            "the +dx +dy corner"
        );
        assert_eq!(cells.iter().map(|c| c.0).sum::<usize>(), 3);
        let img = heatmap(&map).unwrap();
        assert!(img.pixels().any(|p| p.0 == success_colour(1.0)));
        assert!(
            img.pixels().any(|p| p.0 == [200; 3]),
            "empty cells are grey"
        );
    }
}
