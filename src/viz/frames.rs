//! Frame composition: camera frames scaled up for viewing, attention points drawn on
//! them, and frames laid side by side (the closed-loop GIFs, the open-loop strips).

use image::{Rgb, RgbImage};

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

/// `left` and `right` side by side on a black canvas as tall as the taller one.
pub fn side_by_side(left: &RgbImage, right: &RgbImage) -> RgbImage {
    let mut pair = RgbImage::new(
        left.width() + right.width(),
        left.height().max(right.height()),
    );
    image::imageops::replace(&mut pair, left, 0, 0);
    image::imageops::replace(&mut pair, right, i64::from(left.width()), 0);
    pair
}

/// The view of a model step: the `side`×`side` frame scaled up by `scale`, with the
/// encoder's attention points as crosses and the predicted ones as hollow crosses.
pub fn attention_view(
    frame: &[u8],
    side: usize,
    scale: u32,
    encoded: &[[f32; 2]],
    predicted: &[[f32; 2]],
) -> RgbImage {
    let mut view = upscale(frame, side, scale);
    draw_points(&mut view, encoded, false);
    draw_points(&mut view, predicted, true);
    view
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_land_where_their_coordinates_say_and_frames_compose() {
        let frame = vec![10u8; 4 * 4 * 3];
        let view = attention_view(&frame, 4, 8, &[[0.0, 0.0]], &[[1.0, 1.0]]);
        assert_eq!(view.dimensions(), (32, 32));
        // The filled cross of point 0 at the top-left corner; the hollow one (point 0's
        // colour too) leaves the bottom-right centre pixel alone.
        assert_eq!(view.get_pixel(0, 0).0, POINT_COLORS[0]);
        assert_eq!(view.get_pixel(31, 31).0, [10, 10, 10]);
        assert_eq!(view.get_pixel(30, 31).0, POINT_COLORS[0]);
        assert_eq!(view.get_pixel(16, 16).0, [10, 10, 10]);
        let pair = side_by_side(&view, &RgbImage::new(8, 40));
        assert_eq!(pair.dimensions(), (40, 40));
        assert_eq!(pair.get_pixel(0, 0).0, POINT_COLORS[0]);
    }
}
