//! Reference videos from files: a GIF, a folder of PNG frames, or a dataset episode
//! (`DATASET_DIR#INDEX`), each resized to the model's frame size; and what a dropped or
//! opened path is.

use anyhow::{Context, bail, ensure};
use groot_core::data::Dataset;
use groot_core::data::manifest::MANIFEST;
use groot_core::env::Frame;
use image::imageops::{self, FilterType};
use image::{AnimationDecoder, RgbImage};
use std::path::{Path, PathBuf};

/// A reference video and where it came from.
#[derive(Clone, Debug)]
pub struct Video {
    /// A short name for people ("stack.gif", "data#3").
    pub name: String,
    /// Its frames, at the size they were asked for.
    pub frames: Vec<Frame>,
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
    if has_extension(path, "gif") {
        return Ok(Source::Video(path.to_path_buf()));
    }
    bail!(
        "{}: not something the inspector opens (a run or dataset directory, a .gif, a folder of PNGs, or DATASET#EPISODE)",
        path.display()
    )
}

/// Reads the video at `path`, every frame resized to `size` x `size`.
pub fn load(path: &Path, size: u32) -> anyhow::Result<Video> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string());
    let images = if let Some((dir, index)) = episode_ref(path) {
        episode_images(&dir, index)?
    } else if path.is_dir() {
        let files = png_frames(path)?;
        ensure!(
            !files.is_empty(),
            "{}: no .png frames in it",
            path.display()
        );
        files
            .iter()
            .map(|f| read_png(f))
            .collect::<anyhow::Result<_>>()?
    } else if has_extension(path, "gif") {
        gif_images(path)?
    } else {
        bail!(
            "{}: a reference video is a .gif, a folder of PNGs, or DATASET#EPISODE",
            path.display()
        );
    };
    ensure!(
        !images.is_empty(),
        "{}: the video has no frames",
        path.display()
    );
    let frames = images.iter().map(|i| resized(i, size)).collect();
    Ok(Video { name, frames })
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

fn episode_images(dir: &Path, index: usize) -> anyhow::Result<Vec<RgbImage>> {
    let episode = Dataset::open(dir)?.episode(index)?;
    Ok((0..=episode.length())
        .map(|t| episode.frame(t).to_image())
        .collect())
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
    Ok(image::open(path)
        .with_context(|| format!("{}: not a readable PNG", path.display()))?
        .to_rgb8())
}

fn gif_images(path: &Path) -> anyhow::Result<Vec<RgbImage>> {
    let file =
        std::fs::File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    let decoder = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(file))
        .with_context(|| format!("{}: not a GIF", path.display()))?;
    let frames = decoder
        .into_frames()
        .collect_frames()
        .with_context(|| format!("{}: a frame does not decode", path.display()))?;
    Ok(frames
        .into_iter()
        .map(|f| image::DynamicImage::ImageRgba8(f.into_buffer()).to_rgb8())
        .collect())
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
