//! Reference videos from files, and what the inspector makes of a path.

use std::path::{Path, PathBuf};
use std::process::Command;

use groot::video::{Source, classify, load};
use groot_core::data::Dataset;

fn demo(part: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/demo")
        .join(part)
}

#[test]
fn paths_are_told_apart() {
    assert_eq!(
        classify(&demo("run")).unwrap(),
        Source::Checkpoint(demo("run"))
    );
    assert_eq!(
        classify(&demo("data")).unwrap(),
        Source::Dataset(demo("data"))
    );
    let episode = PathBuf::from(format!("{}#3", demo("data").display()));
    assert_eq!(classify(&episode).unwrap(), Source::Video(episode.clone()));
    let err = classify(&demo("run/config.toml")).unwrap_err().to_string();
    assert!(
        err.contains("config.toml") && err.contains("not something"),
        "{err}"
    );
    let err = classify(Path::new("/nonexistent/x.gif"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("/nonexistent/x.gif"), "{err}");
}

#[test]
fn a_dataset_episode_is_its_stored_frames() {
    let episode = Dataset::open(&demo("data")).unwrap().episode(2).unwrap();
    let video = load(Path::new(&format!("{}#2", demo("data").display())), 64).unwrap();
    assert_eq!(video.frames.len(), episode.length() + 1);
    assert_eq!(
        video.frames[7],
        episode.frame(7),
        "at the stored size, frames are untouched"
    );
}

#[test]
fn a_gif_from_groot_data_gif_loads_without_its_caption() {
    let dir = tempfile::tempdir().unwrap();
    let gif = dir.path().join("clip.gif");
    let status = Command::new(env!("CARGO_BIN_EXE_groot"))
        .args(["data", "gif"])
        .arg(demo("data"))
        .args(["--episode", "1", "--scale", "2", "--out"])
        .arg(&gif)
        .status()
        .unwrap();
    assert!(status.success());
    let episode = Dataset::open(&demo("data")).unwrap().episode(1).unwrap();
    let video = load(&gif, 64).unwrap();
    assert_eq!(video.frames.len(), episode.length() + 1);
    let frame = &video.frames[0];
    assert_eq!((frame.width, frame.height), (64, 64));
    // Downscaled from 2x nearest-neighbour and GIF's palette: close to the stored frame,
    // and the caption (white with dark text) is cropped away.
    let stored = episode.frame(0);
    let error: f64 = frame
        .rgb
        .iter()
        .zip(&stored.rgb)
        .map(|(a, b)| (f64::from(*a) - f64::from(*b)).abs())
        .sum::<f64>()
        / stored.rgb.len() as f64;
    assert!(error < 12.0, "mean absolute error {error}");
}

#[test]
fn a_folder_of_pngs_loads_in_name_order() {
    let dir = tempfile::tempdir().unwrap();
    let episode = Dataset::open(&demo("data")).unwrap().episode(0).unwrap();
    for t in [0usize, 1, 2, 10] {
        episode
            .frame(t)
            .to_image()
            .save(dir.path().join(format!("f{t:03}.png")))
            .unwrap();
    }
    std::fs::write(dir.path().join("notes.txt"), "not a frame").unwrap();
    assert_eq!(
        classify(dir.path()).unwrap(),
        Source::Video(dir.path().to_path_buf())
    );
    let video = load(dir.path(), 64).unwrap();
    assert_eq!(video.frames.len(), 4);
    assert_eq!(video.frames[3], episode.frame(10));
}

#[test]
fn a_broken_gif_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let gif = dir.path().join("broken.gif");
    std::fs::write(&gif, b"GIF89a not really").unwrap();
    let err = format!("{:#}", load(&gif, 64).unwrap_err());
    assert!(err.contains("broken.gif"), "{err}");
}
