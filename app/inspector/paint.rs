//! Drawing helpers the panels share: frames as textures, colours for families and blocks,
//! a perceptual colour map for probabilities.

use egui::{Color32, ColorImage, TextureHandle, TextureOptions};
use groot_core::env::Frame;
use groot_core::env::tabletop::blocks::Block;
use groot_core::env::tabletop::tasks::Family;

/// A frame as an egui image.
pub fn color_image(frame: &Frame) -> ColorImage {
    ColorImage::from_rgb([frame.width as usize, frame.height as usize], &frame.rgb)
}

/// A texture that is re-uploaded only when its key changes.
#[derive(Default)]
pub struct CachedTexture<K> {
    key: Option<K>,
    texture: Option<TextureHandle>,
}

impl<K: PartialEq + Clone> CachedTexture<K> {
    /// The texture for `key`, drawing it with `draw` when the key is new.
    pub fn get(
        &mut self,
        ctx: &egui::Context,
        name: &str,
        key: &K,
        draw: impl FnOnce() -> ColorImage,
    ) -> &TextureHandle {
        if self.key.as_ref() != Some(key) || self.texture.is_none() {
            let options = TextureOptions::NEAREST;
            match &mut self.texture {
                Some(t) => t.set(draw(), options),
                None => self.texture = Some(ctx.load_texture(name, draw(), options)),
            }
            self.key = Some(key.clone());
        }
        self.texture.as_ref().expect("set above")
    }
}

/// Categorical colours (matplotlib's tab10, first six).
pub const PALETTE: [Color32; 6] = [
    Color32::from_rgb(31, 119, 180),
    Color32::from_rgb(255, 127, 14),
    Color32::from_rgb(44, 160, 44),
    Color32::from_rgb(214, 39, 40),
    Color32::from_rgb(148, 103, 189),
    Color32::from_rgb(23, 190, 207),
];

/// One colour per task family.
pub fn family_colour(family: Family) -> Color32 {
    PALETTE[family as usize % PALETTE.len()]
}

/// One colour per block: its own colour, darker for the second shape.
pub fn block_colour(block: Block) -> Color32 {
    let [r, g, b] = block.colour().rgb();
    let index = Block::ALL.iter().position(|b| *b == block).unwrap_or(0);
    let shade = if index % 2 == 0 { 1.0 } else { 0.55 };
    let channel = |v: f32| (v * shade * 255.0).round().clamp(0.0, 255.0) as u8;
    Color32::from_rgb(channel(r), channel(g), channel(b))
}

/// Colour for labeled (true) and unlabeled segments.
pub fn label_colour(labeled: bool) -> Color32 {
    if labeled {
        Color32::from_rgb(230, 120, 20)
    } else {
        Color32::from_rgb(60, 110, 200)
    }
}

/// A viridis-like ramp for `t` in [0, 1].
pub fn ramp(t: f32) -> Color32 {
    const STOPS: [[f32; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let x = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f32;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f32;
    let mix = |c: usize| (STOPS[i][c] + (STOPS[i + 1][c] - STOPS[i][c]) * f).round() as u8;
    Color32::from_rgb(mix(0), mix(1), mix(2))
}
