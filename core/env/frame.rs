//! An RGB image, row-major, 3 bytes a pixel.

/// One RGB frame: `height` rows of `width` pixels, 3 bytes each.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `height * width * 3` bytes, row-major, RGB.
    pub rgb: Vec<u8>,
}

impl Frame {
    /// Wraps raw bytes, checking that they match the size.
    pub fn new(width: u32, height: u32, rgb: Vec<u8>) -> anyhow::Result<Self> {
        let expected = width as usize * height as usize * 3;
        anyhow::ensure!(
            rgb.len() == expected,
            "frame of {width}x{height} needs {expected} bytes, got {}",
            rgb.len()
        );
        Ok(Self { width, height, rgb })
    }

    /// Converts to an `image` buffer (for PNG and GIF output).
    pub fn to_image(&self) -> image::RgbImage {
        image::RgbImage::from_raw(self.width, self.height, self.rgb.clone())
            .expect("Frame keeps its byte count equal to width * height * 3")
    }
}
