//! The screen to observation map: max of two grayscale frames, then an area resize
//! (OpenCV's INTER_AREA, which gym's AtariPreprocessing uses) to 84 x 84.

use crate::env::Frame;

/// Area resampling from one size to another, with the weights computed once.
#[derive(Clone, Debug, PartialEq)]
pub struct Resizer {
    in_width: usize,
    out_width: usize,
    out_height: usize,
    columns: Vec<Vec<(usize, f32)>>,
    rows: Vec<Vec<(usize, f32)>>,
}

impl Resizer {
    /// Resamples `in_width x in_height` images to `out_width x out_height`.
    pub fn new(in_width: usize, in_height: usize, out_width: usize, out_height: usize) -> Self {
        Self {
            in_width,
            out_width,
            out_height,
            columns: area_weights(in_width, out_width),
            rows: area_weights(in_height, out_height),
        }
    }

    /// The pixelwise maximum of `a` and `b`, resized.
    pub fn max_pooled(&self, a: &[u8], b: &[u8]) -> Vec<u8> {
        let pooled: Vec<u8> = a.iter().zip(b).map(|(x, y)| *x.max(y)).collect();
        self.resize(&pooled)
    }

    /// `image` (row-major, one byte a pixel) resized, each output pixel the mean of the
    /// input area it covers, rounded.
    pub fn resize(&self, image: &[u8]) -> Vec<u8> {
        let in_height = self
            .rows
            .iter()
            .flatten()
            .map(|(r, _)| r + 1)
            .max()
            .unwrap_or(0);
        assert_eq!(image.len(), self.in_width * in_height, "image size");
        let mut across = vec![0f32; in_height * self.out_width]; // [in rows, out columns]
        for (row, line) in image.chunks_exact(self.in_width).enumerate() {
            for (x, weights) in self.columns.iter().enumerate() {
                across[row * self.out_width + x] =
                    weights.iter().map(|&(c, w)| w * line[c] as f32).sum();
            }
        }
        let mut out = Vec::with_capacity(self.out_width * self.out_height);
        for weights in &self.rows {
            for x in 0..self.out_width {
                let v: f32 = weights
                    .iter()
                    .map(|&(r, w)| w * across[r * self.out_width + x])
                    .sum();
                out.push(v.round().clamp(0.0, 255.0) as u8);
            }
        }
        out
    }
}

/// For each output cell along an axis, the input cells it covers and their share of it.
fn area_weights(inputs: usize, outputs: usize) -> Vec<Vec<(usize, f32)>> {
    let scale = inputs as f64 / outputs as f64;
    (0..outputs)
        .map(|o| {
            let (start, end) = (o as f64 * scale, (o + 1) as f64 * scale);
            (start.floor() as usize..(end.ceil() as usize).min(inputs))
                .filter_map(|i| {
                    let overlap = (end.min(i as f64 + 1.0) - start.max(i as f64)).max(0.0);
                    (overlap > 1e-9).then_some((i, (overlap / scale) as f32))
                })
                .collect()
        })
        .collect()
}

/// Observations the model reads at once. A single Atari screen does not say which way the
/// ball moves, so the model's input frame carries the last `STACK` grayscale observations in
/// its colour channels, oldest in red, newest in blue (d4rl stacks 4 as channels of its CNN;
/// the backbone here reads 3). An episode's first observation stands in for those before it.
pub const STACK: usize = 3;

/// The model's input frame at step `t` from `observation(k)`, the grayscale observation
/// `k` (all `side * side`): channel c holds observation `max(t + c + 1 - STACK, 0)`.
pub fn stacked_frame<'a>(t: usize, side: u32, observation: impl Fn(usize) -> &'a [u8]) -> Frame {
    let layers: [&[u8]; STACK] =
        std::array::from_fn(|c| observation((t + c + 1).saturating_sub(STACK)));
    let mut rgb = Vec::with_capacity(layers[0].len() * STACK);
    for i in 0..layers[0].len() {
        rgb.extend(layers.iter().map(|layer| layer[i]));
    }
    Frame::new(side, side, rgb).expect("square observations of side * side bytes")
}

/// A grayscale observation as the RGB frame the model and the inspector read (R = G = B).
pub fn gray_frame(gray: &[u8], side: u32) -> Frame {
    let rgb = gray.iter().flat_map(|&v| [v, v, v]).collect();
    Frame::new(side, side, rgb).expect("a square observation of side * side bytes")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stacked_frame_holds_the_last_three_observations_oldest_first() {
        let observations: Vec<Vec<u8>> = (0..5u8).map(|k| vec![10 * k; 4]).collect();
        let at = |t| stacked_frame(t, 2, |k| observations[k].as_slice()).rgb;
        assert_eq!(&at(4)[..3], &[20, 30, 40]);
        assert_eq!(&at(1)[..3], &[0, 0, 10], "the first observation repeats");
        assert_eq!(at(0), vec![0; 12]);
        assert!(at(3).chunks(3).all(|p| p == [10, 20, 30]), "every pixel");
    }

    #[test]
    fn area_weights_cover_each_output_once() {
        for (inputs, outputs) in [(160, 84), (210, 84), (84, 84), (7, 3)] {
            for weights in area_weights(inputs, outputs) {
                let total: f32 = weights.iter().map(|(_, w)| w).sum();
                assert!((total - 1.0).abs() < 1e-5, "{inputs}->{outputs}: {total}");
            }
        }
    }

    #[test]
    fn resizing_keeps_a_constant_image_and_averages_blocks() {
        let resizer = Resizer::new(4, 4, 2, 2);
        assert_eq!(resizer.resize(&[7; 16]), vec![7; 4]);
        #[rustfmt::skip]
        let image = [
            0, 2, 10, 10,
            4, 6, 10, 10,
            0, 0, 255, 255,
            0, 0, 255, 255,
        ];
        assert_eq!(resizer.resize(&image), vec![3, 10, 0, 255]);
    }

    #[test]
    fn max_pooling_takes_the_brighter_pixel() {
        let resizer = Resizer::new(2, 1, 2, 1);
        assert_eq!(resizer.max_pooled(&[5, 200], &[90, 1]), vec![90, 200]);
    }

    #[test]
    fn screens_resize_to_84_by_84() {
        let resizer = Resizer::new(160, 210, 84, 84);
        let screen: Vec<u8> = (0..160 * 210).map(|i| (i % 251) as u8).collect();
        assert_eq!(resizer.resize(&screen).len(), 84 * 84);
        assert_eq!(gray_frame(&vec![9; 84 * 84], 84).rgb.len(), 84 * 84 * 3);
    }
}
