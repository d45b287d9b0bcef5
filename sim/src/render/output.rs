//! Rendered frames and image files (PNG, animated GIF).

use super::RenderError;
use image::{Delay, RgbImage, RgbaImage};
use std::path::Path;

/// One rendered image: `[height, width, 3]` bytes, rows top to bottom.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl Frame {
    pub(crate) fn new(width: u32, height: u32, data: Vec<u8>) -> Self {
        Self {
            width,
            height,
            data,
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The raw `[H, W, 3]` u8 buffer, as datasets store it.
    pub fn as_raw(&self) -> &[u8] {
        &self.data
    }

    /// The pixel at (x, y).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = ((y * self.width + x) * 3) as usize;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// As an `image` RGB image.
    pub fn to_image(&self) -> RgbImage {
        RgbImage::from_raw(self.width, self.height, self.data.clone())
            .unwrap_or_else(|| RgbImage::new(self.width, self.height))
    }
}

fn write_error(path: &Path, e: impl std::fmt::Display) -> RenderError {
    RenderError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Writes an image as PNG.
pub fn save_png(image: &RgbImage, path: impl AsRef<Path>) -> Result<(), RenderError> {
    let path = path.as_ref();
    image
        .save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| write_error(path, e))
}

/// Writes frames as an animated GIF, `delay_ms` per frame, looping forever.
pub fn save_gif(
    frames: &[RgbImage],
    delay_ms: u32,
    path: impl AsRef<Path>,
) -> Result<(), RenderError> {
    let path = path.as_ref();
    if frames.is_empty() {
        return Err(write_error(path, "no frames to write"));
    }
    let file = std::fs::File::create(path).map_err(|e| write_error(path, e))?;
    let mut encoder =
        image::codecs::gif::GifEncoder::new_with_speed(std::io::BufWriter::new(file), 10);
    encoder
        .set_repeat(image::codecs::gif::Repeat::Infinite)
        .map_err(|e| write_error(path, e))?;
    let delay = Delay::from_numer_denom_ms(delay_ms, 1);
    let frames = frames.iter().map(|f| {
        let rgba: RgbaImage = image::DynamicImage::ImageRgb8(f.clone()).to_rgba8();
        image::Frame::from_parts(rgba, 0, 0, delay)
    });
    encoder
        .encode_frames(frames)
        .map_err(|e| write_error(path, e))
}
