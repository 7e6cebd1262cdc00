//! Reference videos from files: a GIF, an MP4 (H.264, sampled at the control rate), a
//! folder of PNG frames, or a dataset episode
//! (`DATASET_DIR#INDEX`), each resized to the model's frame size; and what a dropped or
//! opened path is.

use anyhow::{Context, bail, ensure};
use groot_core::data::Dataset;
use groot_core::data::manifest::MANIFEST;
use groot_core::env::Frame;
use groot_core::env::tabletop::physics::CONTROL_HZ;
use image::imageops::{self, FilterType};
use image::{AnimationDecoder, ImageDecoder, Limits, RgbImage};
use std::path::{Path, PathBuf};

/// The widest and tallest image a reference video may have (a GIF's logical screen, a PNG).
pub const MAX_SIDE: u32 = 4096;
/// The most frames a reference video may have.
pub const MAX_FRAMES: usize = 4096;
/// The most pixels a reference video may decode in all (every GIF frame is composited onto
/// its whole logical screen): 2^27, 500 frames of 512 x 512, about 5 s of decoding and
/// resizing on this project's 2-core machine.
pub const MAX_PIXELS: u64 = 1 << 27;
/// The most bytes a decoder may allocate for one image: one RGBA screen of `MAX_SIDE`.
const MAX_ALLOC: u64 = (MAX_SIDE as u64) * (MAX_SIDE as u64) * 4;

/// Where a reference video's frames were recorded, when that is known (a dataset episode or
/// an oracle demonstration): its task, the episode's first state, and each frame's state.
#[derive(Clone, Debug)]
pub struct Staging {
    /// The task the frames show being done.
    pub task: groot_core::env::tabletop::tasks::Task,
    /// The episode's first state (goal regions may be relative to it).
    pub start: groot_core::env::tabletop::physics::SimState,
    /// The state of every frame.
    pub states: Vec<groot_core::env::tabletop::physics::SimState>,
}

impl Staging {
    /// Steps `range` of a dataset episode (observations `range.start..=range.end`).
    pub fn of_episode(
        episode: &groot_core::data::Episode,
        range: std::ops::RangeInclusive<usize>,
    ) -> anyhow::Result<Self> {
        Ok(Self {
            task: episode.record.task.clone(),
            start: episode.state(0)?,
            states: range
                .map(|t| episode.state(t))
                .collect::<anyhow::Result<_>>()?,
        })
    }
}

/// A reference video and where it came from.
#[derive(Clone, Debug)]
pub struct Video {
    /// A short name for people ("stack.gif", "data#3").
    pub name: String,
    /// Its frames, at the size they were asked for.
    pub frames: Vec<Frame>,
    /// Its task and states, when it is a dataset episode.
    pub staging: Option<Staging>,
}

/// What a path given to the inspector holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    /// A run directory from `groot train` (config.toml and checkpoint/).
    Checkpoint(PathBuf),
    /// A dataset directory (manifest.json).
    Dataset(PathBuf),
    /// A reference video: a GIF, a folder of PNGs, or `DATASET_DIR#INDEX`.
    Video(PathBuf),
}

/// Says what `path` is, or why it is none of the things the inspector opens.
pub fn classify(path: &Path) -> anyhow::Result<Source> {
    if episode_ref(path).is_some() {
        return Ok(Source::Video(path.to_path_buf()));
    }
    ensure!(
        path.exists(),
        "{}: no such file or directory",
        path.display()
    );
    if path.is_dir() {
        if path.join("config.toml").is_file() && path.join("checkpoint").is_dir() {
            return Ok(Source::Checkpoint(path.to_path_buf()));
        }
        if path.join(MANIFEST).is_file() {
            return Ok(Source::Dataset(path.to_path_buf()));
        }
        if !png_frames(path)?.is_empty() {
            return Ok(Source::Video(path.to_path_buf()));
        }
        bail!(
            "{}: not a run (config.toml + checkpoint/), a dataset ({MANIFEST}) or a folder of PNG frames",
            path.display()
        );
    }
    if has_extension(path, "gif") || has_extension(path, "mp4") {
        return Ok(Source::Video(path.to_path_buf()));
    }
    bail!(
        "{}: not something the inspector opens (a run or dataset directory, a .gif or .mp4, a folder of PNGs, or DATASET#EPISODE)",
        path.display()
    )
}

/// Reads the video at `path`, every frame resized to `size` x `size`.
pub fn load(path: &Path, size: u32) -> anyhow::Result<Video> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string());
    let mut budget = Budget::new(path);
    let mut frames = Vec::new();
    let mut staging = None;
    let mut keep = |image: &RgbImage| -> anyhow::Result<()> {
        budget.take(image.width(), image.height())?;
        frames.push(resized(image, size));
        Ok(())
    };
    if let Some((dir, index)) = episode_ref(path) {
        staging = Some(episode_images(&dir, index, &mut keep)?);
    } else if path.is_dir() {
        let files = png_frames(path)?;
        ensure!(
            !files.is_empty(),
            "{}: no .png frames in it",
            path.display()
        );
        ensure!(
            files.len() <= MAX_FRAMES,
            "{}: {} .png frames, more than the {MAX_FRAMES} a reference video may have",
            path.display(),
            files.len()
        );
        for file in &files {
            keep(&read_png(file)?)?;
        }
    } else if has_extension(path, "gif") {
        gif_images(path, &mut keep)?;
    } else if has_extension(path, "mp4") {
        // Bounded before decoding starts (crate::mp4); sampled at the control rate.
        crate::mp4::images(path, f64::from(CONTROL_HZ), MAX_FRAMES, &mut |image| {
            frames.push(resized(image, size));
            Ok(())
        })?;
    } else {
        bail!(
            "{}: a reference video is a .gif, an .mp4 (H.264), a folder of PNGs, or DATASET#EPISODE",
            path.display()
        );
    }
    ensure!(
        !frames.is_empty(),
        "{}: the video has no frames",
        path.display()
    );
    Ok(Video {
        name,
        frames,
        staging,
    })
}

/// What a video has decoded so far, against the bounds on frames and pixels.
struct Budget<'a> {
    path: &'a Path,
    frames: usize,
    pixels: u64,
}

impl<'a> Budget<'a> {
    fn new(path: &'a Path) -> Self {
        Self {
            path,
            frames: 0,
            pixels: 0,
        }
    }

    /// Accounts for one more decoded frame of `width` x `height`.
    fn take(&mut self, width: u32, height: u32) -> anyhow::Result<()> {
        self.frames += 1;
        self.pixels += u64::from(width) * u64::from(height);
        ensure!(
            self.frames <= MAX_FRAMES,
            "{}: more than the {MAX_FRAMES} frames a reference video may have",
            self.path.display()
        );
        ensure!(
            self.pixels <= MAX_PIXELS,
            "{}: its frames decode to more than {MAX_PIXELS} pixels in all (frame {} is {width}x{height})",
            self.path.display(),
            self.frames
        );
        Ok(())
    }
}

/// The decoder limits every reference video is read under.
fn limits() -> Limits {
    let mut limits = Limits::default();
    limits.max_image_width = Some(MAX_SIDE);
    limits.max_image_height = Some(MAX_SIDE);
    limits.max_alloc = Some(MAX_ALLOC);
    limits
}

/// `DIR#INDEX` where DIR is a dataset.
fn episode_ref(path: &Path) -> Option<(PathBuf, usize)> {
    let text = path.to_str()?;
    let (dir, index) = text.rsplit_once('#')?;
    let index = index.parse().ok()?;
    Path::new(dir)
        .join(MANIFEST)
        .is_file()
        .then(|| (PathBuf::from(dir), index))
}

fn episode_images(
    dir: &Path,
    index: usize,
    keep: &mut impl FnMut(&RgbImage) -> anyhow::Result<()>,
) -> anyhow::Result<Staging> {
    let episode = Dataset::open(dir)?.episode(index)?;
    for t in 0..=episode.length() {
        keep(&episode.frame(t).to_image())?;
    }
    Staging::of_episode(&episode, 0..=episode.length())
}

/// The folder's .png files, in name order.
fn png_frames(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && has_extension(p, "png"))
        .collect();
    files.sort();
    Ok(files)
}

fn read_png(path: &Path) -> anyhow::Result<RgbImage> {
    let unreadable = || format!("{}: not a readable PNG", path.display());
    let mut decoder = image::ImageReader::open(path)
        .with_context(|| format!("{}: cannot open", path.display()))?
        .with_guessed_format()
        .with_context(unreadable)?
        .into_decoder() // reads the header only
        .with_context(unreadable)?;
    check_side(path, decoder.dimensions(), "a reference frame may be")?;
    decoder.set_limits(limits()).with_context(unreadable)?;
    Ok(image::DynamicImage::from_decoder(decoder)
        .with_context(unreadable)?
        .to_rgb8())
}

/// Refuses an image (a PNG, a GIF's screen) wider or taller than [`MAX_SIDE`].
fn check_side(path: &Path, (width, height): (u32, u32), what: &str) -> anyhow::Result<()> {
    ensure!(
        width <= MAX_SIDE && height <= MAX_SIDE,
        "{}: {width}x{height}, larger than the {MAX_SIDE}x{MAX_SIDE} {what}",
        path.display()
    );
    Ok(())
}

/// Decodes the GIF frame by frame, each composited onto its logical screen and handed to
/// `keep` before the next is decoded.
fn gif_images(
    path: &Path,
    keep: &mut impl FnMut(&RgbImage) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let file =
        std::fs::File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    let mut decoder = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(file))
        .with_context(|| format!("{}: not a GIF", path.display()))?;
    check_side(
        path,
        decoder.dimensions(),
        "screen a reference video may have",
    )?;
    decoder
        .set_limits(limits())
        .with_context(|| format!("{}: beyond the decoder's limits", path.display()))?;
    for frame in decoder.into_frames() {
        let frame =
            frame.with_context(|| format!("{}: a frame does not decode", path.display()))?;
        keep(&image::DynamicImage::ImageRgba8(frame.into_buffer()).to_rgb8())?;
    }
    Ok(())
}

/// The largest centred square of `image`, scaled to `size` x `size`. Clips `groot data gif`
/// writes carry a caption under the frame; the square crop from the top drops it.
fn resized(image: &RgbImage, size: u32) -> Frame {
    let side = image.width().min(image.height());
    let x = (image.width() - side) / 2;
    let square = imageops::crop_imm(image, x, 0, side, side).to_image();
    let scaled = if side == size {
        square
    } else {
        imageops::resize(&square, size, size, FilterType::Triangle)
    };
    Frame::new(size, size, scaled.into_raw()).expect("resize gives size x size RGB")
}

fn has_extension(path: &Path, ext: &str) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case(ext))
}
