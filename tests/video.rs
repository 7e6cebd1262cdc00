//! Reference videos from files, and what the inspector makes of a path.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::{mp4, square};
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

/// A GIF of `frames` 1x1 images on a `side` x `side` logical screen (a few bytes each).
fn tiny_frames_on_a_screen(side: u16, frames: usize) -> Vec<u8> {
    let mut gif = b"GIF89a".to_vec();
    gif.extend(side.to_le_bytes());
    gif.extend(side.to_le_bytes());
    gif.extend([0x80, 0, 0]); // a global colour table of two colours
    gif.extend([0, 0, 0, 255, 255, 255]);
    for _ in 0..frames {
        gif.extend([0x2c, 0, 0, 0, 0, 1, 0, 1, 0, 0]); // a 1x1 image at the origin
        gif.extend([2, 2, 0x44, 0x01, 0]); // LZW: clear, pixel 0, end
    }
    gif.push(0x3b);
    gif
}

#[test]
fn a_gif_with_a_huge_screen_is_refused_before_it_is_decoded() {
    let dir = tempfile::tempdir().unwrap();
    let gif = dir.path().join("screen.gif");
    std::fs::write(&gif, tiny_frames_on_a_screen(65535, 1)).unwrap();
    assert!(std::fs::metadata(&gif).unwrap().len() < 64);
    let err = format!("{:#}", load(&gif, 64).unwrap_err());
    assert!(
        err.contains("screen.gif") && err.contains("65535x65535") && err.contains("4096"),
        "{err}"
    );
}

#[test]
fn a_gif_of_many_frames_on_a_large_screen_stops_at_the_pixel_budget() {
    let dir = tempfile::tempdir().unwrap();
    let gif = dir.path().join("many.gif");
    // Each 1x1 frame is composited onto the whole 2000x2000 screen: 40 of them would decode
    // 160 M pixels, more than the 2^27 a reference video may.
    std::fs::write(&gif, tiny_frames_on_a_screen(2000, 40)).unwrap();
    let err = format!("{:#}", load(&gif, 64).unwrap_err());
    assert!(
        err.contains("many.gif") && err.contains("134217728 pixels") && err.contains("frame 34"),
        "{err}"
    );
    // Within the budget the same kind of file is a correct video.
    std::fs::write(&gif, tiny_frames_on_a_screen(64, 3)).unwrap();
    assert_eq!(load(&gif, 64).unwrap().frames.len(), 3);
}

#[test]
fn a_png_larger_than_a_reference_frame_may_be_is_refused_naming_its_size() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    std::fs::create_dir(&frames).unwrap();
    image::RgbImage::new(4097, 8)
        .save(frames.join("000.png"))
        .unwrap();
    let err = format!("{:#}", load(&frames, 64).unwrap_err());
    assert!(
        err.contains("000.png") && err.contains("4097x8") && err.contains("4096"),
        "{err}"
    );
}

/// The column where a frame's bright square starts (its brightest columns' left edge).
fn square_at(frame: &groot_core::env::Frame) -> usize {
    let w = frame.width as usize;
    let bright = |x: usize| {
        (0..frame.height as usize)
            .filter(|&y| frame.rgb[(y * w + x) * 3] > 128)
            .count()
    };
    (0..w)
        .find(|&x| bright(x) > frame.height as usize / 8)
        .expect("a square")
}

#[test]
fn an_mp4_is_decoded_and_sampled_at_the_control_rate() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clip.mp4");
    let times: Vec<f64> = (0..30).map(|k| k as f64 / 30.0).collect();
    std::fs::write(&path, mp4(&times, 30.0)).unwrap();
    assert_eq!(classify(&path).unwrap(), Source::Video(path.clone()));
    let video = load(&path, 64).unwrap();
    // 1 s at 30 frames/s sampled at 10 Hz: the frames shown at 0, 0.1, ... 0.9 s.
    assert_eq!(video.frames.len(), 10);
    for (j, frame) in video.frames.iter().enumerate() {
        let want = square(3 * j);
        let got = square_at(frame);
        assert!(
            got.abs_diff(want) <= 2,
            "frame {j}: square at {got}, shown at {want}"
        );
    }
    // Slower than the rate: a frame is repeated for every sampling time it is shown at.
    let slow = dir.path().join("slow.mp4");
    let times: Vec<f64> = (0..5).map(|k| k as f64 / 5.0).collect();
    std::fs::write(&slow, mp4(&times, 5.0)).unwrap();
    let video = load(&slow, 64).unwrap();
    let at: Vec<usize> = video.frames.iter().map(square_at).collect();
    assert_eq!(at.len(), 9, "0, 0.1, ... 0.8 s: {at:?}");
    assert!(
        at.chunks(2)
            .all(|pair| pair.iter().all(|&x| x.abs_diff(pair[0]) <= 2))
    );
}

#[test]
fn bad_mp4s_are_one_line_errors_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let good: Vec<u8> = mp4(&(0..30).map(|k| k as f64 / 30.0).collect::<Vec<_>>(), 30.0);
    let write = |name: &str, bytes: &[u8]| {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        path
    };
    let error = |path: &Path| {
        let start = std::time::Instant::now();
        let e = format!("{:#}", load(path, 64).unwrap_err());
        assert!(start.elapsed().as_secs() < 5, "{e}");
        assert!(
            e.contains(&path.display().to_string()) && !e.contains('\n'),
            "{e}"
        );
        e
    };
    for cut in [good.len() / 2, good.len() - 10, 40] {
        let e = error(&write("cut.mp4", &good[..cut]));
        assert!(
            e.contains("truncated") || e.contains("not a readable MP4"),
            "cut at {cut}: {e}"
        );
    }
    let e = error(&write(
        "text.mp4",
        b"this is not a video at all, only some words",
    ));
    assert!(e.contains("not a readable MP4"), "{e}");
    let mut audio = muxide::api::MuxerBuilder::new(Vec::<u8>::new())
        .audio(muxide::api::AudioCodec::Opus, 48_000, 2)
        .build()
        .unwrap();
    for k in 0..10 {
        audio
            .write_audio(k as f64 * 0.02, &[0xFC, 0xFF, 0xFE])
            .unwrap();
    }
    audio.finish_in_place().unwrap();
    let e = error(&write("audio.mp4", &audio.into_writer()));
    assert!(e.contains("no video track"), "{e}");
    // Half an hour long: refused before anything is decoded.
    let e = error(&write("long.mp4", &mp4(&[0.0, 900.0, 1800.0], 30.0)));
    assert!(e.contains("1800.0 s long"), "{e}");
}
