//! Clips a person can watch: an episode's frames, enlarged, with the instruction below (and
//! a rollout's reference video beside its frames).

use crate::session::Record;
use crate::text;
use anyhow::Context;
use groot_core::data::{Dataset, Episode};
use groot_core::env::tabletop::render::Renderer;
use groot_core::env::tabletop::scene::Scene;
use groot_core::env::tabletop::tasks::Objective;
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, RgbImage, RgbaImage, imageops};
use std::path::Path;

/// How to draw a clip.
#[derive(Clone, Copy, Debug)]
pub struct ClipOptions {
    /// Each stored pixel becomes `scale` x `scale` pixels.
    pub scale: u32,
    /// Re-render every frame from its stored state at the enlarged size, with the goal
    /// region drawn in, instead of enlarging the stored pixels.
    pub annotate: bool,
}

/// The frames of `episode` as a person sees them, each with its caption.
pub fn episode_frames(
    dataset: &Dataset,
    episode: &Episode,
    options: ClipOptions,
) -> anyhow::Result<Vec<RgbImage>> {
    let shape = dataset.shape();
    let (width, height) = (
        shape.width as u32 * options.scale,
        shape.height as u32 * options.scale,
    );
    let blocks = dataset.manifest().block_set.blocks();
    let mut renderer = Renderer::new(blocks, width, height)?;
    let start = episode.state(0)?;
    let record = &episode.record;
    let caption_size = (width as f32 / 18.0).clamp(10.0, 18.0);
    let frames = (0..=episode.length())
        .map(|t| {
            let picture = if options.annotate {
                let now = episode.state(t)?;
                let (now_scene, start_scene) =
                    (Scene::new(blocks, &now), Scene::new(blocks, &start));
                let region = record.task.region(&now_scene, &start_scene);
                renderer.render_annotated(&now_scene, &region).to_image()
            } else {
                let stored = episode.frame(t).to_image();
                imageops::resize(&stored, width, height, imageops::FilterType::Nearest)
            };
            let status = format!(
                "{} | step {t}/{} | {}",
                record.family,
                episode.length(),
                if record.labeled {
                    "labeled"
                } else {
                    "label hidden"
                }
            );
            Ok(captioned(
                &picture,
                &record.instruction,
                &status,
                caption_size,
            ))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(pad_to_tallest(frames))
}

/// The frames of a rollout as a person sees them: each observation redrawn `scale` times
/// larger with the goal region, captioned with the instruction, the step and the distance.
pub fn rollout_frames(record: &Record, scale: u32) -> anyhow::Result<Vec<RgbImage>> {
    let h = &record.header;
    let width = h.tabletop.width * scale;
    let mut renderer = Renderer::new(
        h.tabletop.block_set.blocks(),
        width,
        h.tabletop.height * scale,
    )?;
    let caption_size = (width as f32 / 18.0).clamp(10.0, 18.0);
    let blocks = h.tabletop.block_set.blocks();
    let mut beside = Renderer::new(blocks, width, h.tabletop.height * scale)?;
    let frames = (0..record.frames.len())
        .map(|t| {
            let mut picture = record.picture(t, &mut renderer, true).to_image();
            if let Some(reference) = &h.reference {
                let frame = reference.picture(t, &mut beside, blocks).to_image();
                let frame = imageops::resize(
                    &frame,
                    width,
                    picture.height(),
                    imageops::FilterType::Nearest,
                );
                picture = side_by_side(&picture, &frame);
            }
            let status = match t.checked_sub(1).and_then(|s| record.steps.get(s)) {
                Some(s) => format!(
                    "{} | step {t}/{} | {:.3} m to goal{}",
                    h.policy,
                    record.steps.len(),
                    s.distance,
                    if s.success { " | solved" } else { "" }
                ),
                None => format!(
                    "{} | step 0/{} | task: {}",
                    h.policy,
                    record.steps.len(),
                    h.task_sentence
                ),
            };
            captioned(&picture, record.instruction_at(t), &status, caption_size)
        })
        .collect();
    Ok(pad_to_tallest(frames))
}

/// Two rollouts of one episode side by side, step for step (the shorter held at its last
/// frame), each under its run's name; from the step where they part on, the names say so.
pub fn pair_frames(
    records: [&Record; 2],
    names: [&str; 2],
    divergence: Option<usize>,
    scale: u32,
) -> anyhow::Result<Vec<RgbImage>> {
    let [a, b] = [
        rollout_frames(records[0], scale)?,
        rollout_frames(records[1], scale)?,
    ];
    let size = (a[0].width() as f32 / 18.0).clamp(10.0, 18.0);
    let steps = a.len().max(b.len());
    let frames = (0..steps)
        .map(|t| {
            let status = match divergence {
                Some(d) if t > d => format!("acting apart since step {d}"),
                Some(d) => format!("acting alike (they part at step {d})"),
                None => "acting alike throughout".into(),
            };
            let side = |frames: &[RgbImage], name: &str| {
                let frame = &frames[t.min(frames.len() - 1)];
                stack(&caption_band(name, &status, size, frame.width()), frame)
            };
            let sides = pad_to_tallest(vec![side(&a, names[0]), side(&b, names[1])]);
            side_by_side(&sides[0], &sides[1])
        })
        .collect();
    Ok(pad_to_tallest(frames))
}

/// `picture` above a title line and a smaller grey status line.
fn captioned(picture: &RgbImage, title: &str, status: &str, size: f32) -> RgbImage {
    stack(picture, &caption_band(title, status, size, picture.width()))
}

/// A title line and a smaller grey status line, `width` pixels wide.
fn caption_band(title: &str, status: &str, size: f32, width: u32) -> RgbImage {
    let lines = [
        text::Line {
            text: title,
            size,
            colour: [20, 20, 20],
        },
        text::Line {
            text: status,
            size: size * 0.75,
            colour: [110, 110, 110],
        },
    ];
    text::caption(&lines, width)
}

/// Captions may wrap differently from frame to frame; a GIF wants one size.
fn pad_to_tallest(frames: Vec<RgbImage>) -> Vec<RgbImage> {
    let tallest = frames.iter().map(|f| f.height()).max().unwrap_or(0);
    frames
        .into_iter()
        .map(|f| {
            let filler =
                RgbImage::from_pixel(f.width(), tallest - f.height(), image::Rgb([255, 255, 255]));
            stack(&f, &filler)
        })
        .collect()
}

/// `left` and `right` (of one height) in one picture, a 4-pixel dark gap between them.
fn side_by_side(left: &RgbImage, right: &RgbImage) -> RgbImage {
    const GAP: u32 = 4;
    let mut out = RgbImage::from_pixel(
        left.width() + GAP + right.width(),
        left.height().max(right.height()),
        image::Rgb([20, 20, 20]),
    );
    imageops::replace(&mut out, left, 0, 0);
    imageops::replace(&mut out, right, i64::from(left.width() + GAP), 0);
    out
}

/// `top` above `bottom`, both the same width.
fn stack(top: &RgbImage, bottom: &RgbImage) -> RgbImage {
    let mut out = RgbImage::new(top.width(), top.height() + bottom.height());
    imageops::replace(&mut out, top, 0, 0);
    imageops::replace(&mut out, bottom, 0, top.height() as i64);
    out
}

/// Writes `frames` as a looping GIF at `fps`, through a temporary name (nothing is left
/// behind when encoding fails).
pub fn write_gif(frames: &[RgbImage], fps: f32, path: &Path) -> anyhow::Result<()> {
    let mut bytes = Vec::new();
    {
        let mut encoder = GifEncoder::new_with_speed(&mut bytes, 10);
        encoder.set_repeat(Repeat::Infinite)?;
        let delay = Delay::from_numer_denom_ms((1000.0 / fps).round() as u32, 1);
        for frame in frames {
            let rgba: RgbaImage = image::DynamicImage::ImageRgb8(frame.clone()).to_rgba8();
            encoder
                .encode_frame(image::Frame::from_parts(rgba, 0, 0, delay))
                .with_context(|| format!("{}: cannot encode", path.display()))?;
        }
    }
    groot_core::atomic::write_atomic(path, &bytes)
}
