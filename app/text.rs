//! Text drawn into RGB images (captions under GIF frames), with the font egui also ships.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use image::{Rgb, RgbImage};

/// The caption font.
fn font() -> FontRef<'static> {
    FontRef::try_from_slice(epaint_default_fonts::UBUNTU_LIGHT).expect("egui's bundled font parses")
}

/// The longest caption line drawn, in characters; longer text ends in an ellipsis. Language
/// Table's sentences are under 100; a pasted 128 KB sentence once made a 3.5 GB GIF.
pub const MAX_CAPTION_CHARS: usize = 300;

/// `text` cut to [`MAX_CAPTION_CHARS`], ending in "…" when cut.
pub fn clipped(text: &str) -> std::borrow::Cow<'_, str> {
    match text.char_indices().nth(MAX_CAPTION_CHARS) {
        None => text.into(),
        Some(_) => {
            let keep: String = text.chars().take(MAX_CAPTION_CHARS - 1).collect();
            format!("{keep}…").into()
        }
    }
}

/// Splits `text` into lines no wider than `width` pixels at `size`.
pub fn wrap(text: &str, size: f32, width: u32) -> Vec<String> {
    let font = font();
    let scaled = font.as_scaled(PxScale::from(size));
    let measure = |s: &str| -> f32 { s.chars().map(|c| scaled.h_advance(font.glyph_id(c))).sum() };
    let mut lines: Vec<String> = Vec::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        let candidate = if line.is_empty() {
            word.to_string()
        } else {
            format!("{line} {word}")
        };
        if measure(&candidate) <= width as f32 || line.is_empty() {
            line = candidate;
        } else {
            lines.push(std::mem::replace(&mut line, word.to_string()));
        }
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

/// Draws one line of `text` with its top-left corner at (`x`, `y`).
pub fn draw(image: &mut RgbImage, text: &str, x: f32, y: f32, size: f32, colour: [u8; 3]) {
    let font = font();
    let scale = PxScale::from(size);
    let scaled = font.as_scaled(scale);
    let mut caret = x;
    for c in text.chars() {
        let id = font.glyph_id(c);
        let glyph = id.with_scale_and_position(scale, point(caret, y + scaled.ascent()));
        caret += scaled.h_advance(id);
        let Some(outlined) = font.outline_glyph(glyph) else {
            continue;
        };
        let bounds = outlined.px_bounds();
        outlined.draw(|gx, gy, coverage| {
            let (px, py) = (
                bounds.min.x as i32 + gx as i32,
                bounds.min.y as i32 + gy as i32,
            );
            if px < 0 || py < 0 || px >= image.width() as i32 || py >= image.height() as i32 {
                return;
            }
            let pixel = image.get_pixel_mut(px as u32, py as u32);
            for (channel, target) in pixel.0.iter_mut().zip(colour) {
                let old = *channel as f32;
                *channel = (old + (target as f32 - old) * coverage.min(1.0)).round() as u8;
            }
        });
    }
}

/// Line height for `size`.
pub fn line_height(size: f32) -> f32 {
    let font = font();
    let scaled = font.as_scaled(PxScale::from(size));
    scaled.height() + scaled.line_gap()
}

/// One line of a caption: its text, size in pixels and colour.
pub struct Line<'a> {
    /// What it says (wrapped to the band's width).
    pub text: &'a str,
    /// Font size in pixels.
    pub size: f32,
    /// RGB.
    pub colour: [u8; 3],
}

/// A white band `width` wide holding `lines`, each wrapped.
pub fn caption(lines: &[Line], width: u32) -> RgbImage {
    let margin = lines.iter().map(|l| l.size).fold(0.0, f32::max) * 0.4;
    let wrapped: Vec<(Vec<String>, &Line)> = lines
        .iter()
        .map(|l| {
            (
                wrap(
                    &clipped(l.text),
                    l.size,
                    width.saturating_sub(2 * margin.ceil() as u32),
                ),
                l,
            )
        })
        .collect();
    let body: f32 = wrapped
        .iter()
        .map(|(w, l)| w.len() as f32 * line_height(l.size))
        .sum();
    let height = (body + 2.0 * margin).ceil() as u32;
    let mut band = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
    let mut y = margin;
    for (rows, line) in &wrapped {
        for row in rows {
            draw(&mut band, row, margin, y, line.size, line.colour);
            y += line_height(line.size);
        }
    }
    band
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pasted_essay_makes_a_caption_of_bounded_height() {
        let essay = "push the red star left ".repeat(6000); // 138 KB
        assert_eq!(clipped(&essay).chars().count(), MAX_CAPTION_CHARS);
        assert!(clipped(&essay).ends_with('…'));
        assert_eq!(clipped("push the red star left"), "push the red star left");
        let line = |text| Line {
            text,
            size: 14.0,
            colour: [0, 0, 0],
        };
        let band = caption(&[line(&essay)], 256);
        let sentence = caption(&[line(&essay[..MAX_CAPTION_CHARS])], 256);
        assert!(band.height() <= sentence.height() + line_height(14.0).ceil() as u32);
    }
}
