//! Mutation fuzzing of every reader groot has, on stable Rust: start from valid files (a
//! dataset with stored frames and one with rendered frames, a trained run, a GIF, a PNG
//! folder) and apply bit flips, truncations, overwritten integers, field overflows (0, -1,
//! 2^31, u64::MAX) and path swaps; every case must end in an error or a correct result,
//! never a panic, and no allocation may exceed `ALLOCATION_LIMIT`.
//!
//! `GROOT_FUZZ_CASES=N` sets the cases per reader (default 200); README gives the long run.

mod common;
use std::alloc::{GlobalAlloc, Layout, System};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use groot_core::data::Dataset;
use groot_core::data::generate::{GenConfig, generate};
use groot_core::data::manifest::FrameStorage;
use groot_core::env::tabletop::TabletopConfig;
use groot_core::model::Config;
use groot_core::run::Run;
use groot_core::train::{TrainOptions, train};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

/// The largest single allocation any reader may make: README's bound on what a file can
/// make groot allocate.
const ALLOCATION_LIMIT: usize = 2 << 30;

/// The system allocator, refusing anything above the limit (the process then aborts with
/// "memory allocation failed", which fails the test run) and tracking the peak.
struct Bounded;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Bounded {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > ALLOCATION_LIMIT {
            return std::ptr::null_mut();
        }
        let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
        PEAK.fetch_max(live, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Bounded = Bounded;

fn cases() -> usize {
    std::env::var("GROOT_FUZZ_CASES")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(200)
}

/// Integers that overflow sizes, offsets and shape products.
const EXTREMES: [&str; 6] = [
    "0",
    "-1",
    "2147483648",
    "4294967296",
    "18446744073709551615",
    "1e300",
];

/// File names a manifest must never be able to reach.
const PATH_SWAPS: [&str; 6] = [
    "../../etc/passwd",
    "/etc/passwd",
    "/dev/zero",
    "/proc/self/mem",
    "",
    "shards/../../x",
];

/// Bit flips, truncation, an overwritten little-endian integer, or a duplicated chunk.
fn mutate_bytes(bytes: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut out = bytes.to_vec();
    if out.is_empty() {
        return out;
    }
    match rng.random_range(0..4) {
        0 => {
            for _ in 0..rng.random_range(1..=8) {
                let i = rng.random_range(0..out.len());
                out[i] ^= 1 << rng.random_range(0..8);
            }
        }
        1 => out.truncate(rng.random_range(0..out.len())),
        2 => {
            let values = [0u64, u64::MAX, 1 << 31, 1 << 32, u32::MAX as u64];
            let value = values[rng.random_range(0..values.len())].to_le_bytes();
            let width = if rng.random() { 8 } else { 4 };
            let at = rng.random_range(0..out.len());
            for (k, b) in value[..width].iter().enumerate() {
                if let Some(slot) = out.get_mut(at + k) {
                    *slot = *b;
                }
            }
        }
        _ => {
            let start = rng.random_range(0..out.len());
            let end = (start + rng.random_range(1..64)).min(out.len());
            let chunk = out[start..end].to_vec();
            let at = rng.random_range(0..=out.len());
            out.splice(at..at, chunk);
        }
    }
    out
}

/// Every number and string of a JSON value, as JSON pointers.
fn leaves(value: &Value, at: String, out: &mut Vec<(String, bool)>) {
    match value {
        Value::Object(map) => {
            for (k, v) in map {
                leaves(
                    v,
                    format!("{at}/{}", k.replace('~', "~0").replace('/', "~1")),
                    out,
                );
            }
        }
        Value::Array(items) => {
            for (i, v) in items.iter().enumerate() {
                leaves(v, format!("{at}/{i}"), out);
            }
        }
        Value::Number(_) => out.push((at, true)),
        Value::String(_) => out.push((at, false)),
        _ => {}
    }
}

/// A JSON file with one number set to an extreme or one string swapped for a path, or
/// (one case in four) its bytes mutated.
fn mutate_json(bytes: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let Ok(mut value) = serde_json::from_slice::<Value>(bytes) else {
        return mutate_bytes(bytes, rng);
    };
    let mut found = Vec::new();
    leaves(&value, String::new(), &mut found);
    if found.is_empty() || rng.random_range(0..4) == 0 {
        return mutate_bytes(bytes, rng);
    }
    let (pointer, number) = &found[rng.random_range(0..found.len())];
    let slot = value.pointer_mut(pointer).expect("a leaf found above");
    *slot = if *number {
        serde_json::from_str(EXTREMES[rng.random_range(0..EXTREMES.len())]).unwrap()
    } else {
        Value::String(PATH_SWAPS[rng.random_range(0..PATH_SWAPS.len())].into())
    };
    serde_json::to_vec(&value).unwrap()
}

/// A TOML or JSON-lines file with one run of digits replaced by an extreme, or its bytes
/// mutated.
fn mutate_text(bytes: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let text = String::from_utf8_lossy(bytes);
    let runs: Vec<(usize, usize)> = text
        .char_indices()
        .filter(|(i, c)| {
            c.is_ascii_digit() && (*i == 0 || !text.as_bytes()[i - 1].is_ascii_digit())
        })
        .map(|(i, _)| {
            let len = text[i..].bytes().take_while(u8::is_ascii_digit).count();
            (i, i + len)
        })
        .collect();
    if runs.is_empty() || rng.random_range(0..4) == 0 {
        return mutate_bytes(bytes, rng);
    }
    let (start, end) = runs[rng.random_range(0..runs.len())];
    let extreme = EXTREMES[rng.random_range(0..EXTREMES.len())];
    format!("{}{extreme}{}", &text[..start], &text[end..]).into_bytes()
}

/// Copies a directory tree.
fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.path().is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}

/// One reader and the file it is fuzzed through.
struct Target {
    name: &'static str,
    /// The pristine directory the case starts from.
    fixture: PathBuf,
    /// The mutated file, relative to the fixture.
    file: &'static str,
    mutate: fn(&[u8], &mut ChaCha8Rng) -> Vec<u8>,
    /// Reads the mutated copy; Ok or Err are both fine, a panic is not.
    read: fn(&Path) -> anyhow::Result<()>,
}

/// Everything a dataset gives: the manifest, every episode's rows, frames and actions, and
/// an episode as a reference video.
fn read_dataset(dir: &Path) -> anyhow::Result<()> {
    let dataset = Dataset::open(dir)?;
    for i in 0..dataset.len().min(6) {
        let episode = dataset.episode(i)?;
        for t in 0..=episode.length().min(40) {
            episode.frame(t);
        }
        for t in 0..episode.length().min(40) {
            episode.action(t);
        }
    }
    groot::video::load(Path::new(&format!("{}#1", dir.display())), 16)?;
    Ok(())
}

/// A run's config, tokenizer, weights, state and logs.
fn read_run(dir: &Path) -> anyhow::Result<()> {
    let run = Run::open(dir)?;
    run.load_model(&burn::tensor::Device::flex())?;
    groot_core::train::run::read_metrics(dir)?;
    groot_core::train::validate::read_validation(dir);
    Ok(())
}

fn read_video(path: &Path) -> anyhow::Result<()> {
    groot::video::load(path, 16).map(|_| ())
}

struct Fixtures {
    _tmp: tempfile::TempDir,
    stored: PathBuf,
    rendered: PathBuf,
    run: PathBuf,
    gif: PathBuf,
    pngs: PathBuf,
    mp4: PathBuf,
}

fn fixtures() -> Fixtures {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = |name: &str, frames| {
        let dir = tmp.path().join(name);
        let config = GenConfig {
            episodes: 6,
            seed: 5,
            tabletop: TabletopConfig {
                width: 16,
                height: 16,
                ..TabletopConfig::default()
            },
            episodes_per_shard: 3,
            frames,
            ..GenConfig::default()
        };
        generate(&config, &dir, false, &|| {}).unwrap();
        dir
    };
    let stored = dataset("stored", FrameStorage::Stored);
    let rendered = dataset("rendered", FrameStorage::Rendered);
    let run = tmp.path().join("run");
    let config = Config::parse(include_str!("../assets/configs/tiny.toml")).unwrap();
    let options = TrainOptions {
        data: stored.clone(),
        config: Some(config),
        out: run.clone(),
        steps: 1,
        resume: false,
        init: None,
        device: burn::tensor::Device::flex(),
    };
    train(&options, |_| {}).unwrap();
    let video = groot::video::load(Path::new(&format!("{}#0", stored.display())), 16).unwrap();
    let images: Vec<image::RgbImage> = video.frames.iter().map(|f| f.to_image()).collect();
    let gif = tmp.path().join("gif");
    std::fs::create_dir(&gif).unwrap();
    groot::clip::write_gif(&images[..4], 10.0, &gif.join("clip.gif")).unwrap();
    let pngs = tmp.path().join("pngs");
    std::fs::create_dir(&pngs).unwrap();
    for (i, image) in images[..3].iter().enumerate() {
        image.save(pngs.join(format!("{i:03}.png"))).unwrap();
    }
    let mp4 = tmp.path().join("mp4");
    std::fs::create_dir(&mp4).unwrap();
    let times: Vec<f64> = (0..12).map(|k| k as f64 / 30.0).collect();
    std::fs::write(mp4.join("clip.mp4"), common::mp4(&times, 30.0)).unwrap();
    Fixtures {
        _tmp: tmp,
        stored,
        rendered,
        run,
        gif,
        pngs,
        mp4,
    }
}

fn shard_of(dir: &Path) -> &'static str {
    let manifest: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    let file = manifest["shards"][0]["file"].as_str().unwrap().to_string();
    Box::leak(file.into_boxed_str())
}

fn targets(f: &Fixtures) -> Vec<Target> {
    let weights =
        Box::leak(format!("checkpoint/{}", groot_core::run::WEIGHTS_FILE).into_boxed_str());
    let dataset =
        |name, fixture: &PathBuf, file, mutate: fn(&[u8], &mut ChaCha8Rng) -> Vec<u8>| Target {
            name,
            fixture: fixture.clone(),
            file,
            mutate,
            read: read_dataset,
        };
    let run = |name, file, mutate: fn(&[u8], &mut ChaCha8Rng) -> Vec<u8>| Target {
        name,
        fixture: f.run.clone(),
        file,
        mutate,
        read: read_run,
    };
    vec![
        dataset(
            "manifest (stored frames)",
            &f.stored,
            "manifest.json",
            mutate_json,
        ),
        dataset(
            "manifest (rendered frames)",
            &f.rendered,
            "manifest.json",
            mutate_json,
        ),
        dataset(
            "shard (stored frames)",
            &f.stored,
            shard_of(&f.stored),
            mutate_bytes,
        ),
        dataset(
            "shard (rendered frames)",
            &f.rendered,
            shard_of(&f.rendered),
            mutate_bytes,
        ),
        run("config.toml", "config.toml", mutate_text),
        run("tokenizer.json", "tokenizer.json", mutate_json),
        run("weights", weights, mutate_bytes),
        run("state.json", "checkpoint/state.json", mutate_json),
        run("metrics.jsonl", "metrics.jsonl", mutate_text),
        run("validation.jsonl", "validation.jsonl", mutate_text),
        Target {
            name: "GIF",
            fixture: f.gif.clone(),
            file: "clip.gif",
            mutate: mutate_bytes,
            read: |dir| read_video(&dir.join("clip.gif")),
        },
        Target {
            name: "MP4",
            fixture: f.mp4.clone(),
            file: "clip.mp4",
            mutate: mutate_bytes,
            read: |dir| read_video(&dir.join("clip.mp4")),
        },
        Target {
            name: "PNG folder",
            fixture: f.pngs.clone(),
            file: "001.png",
            mutate: mutate_bytes,
            read: read_video,
        },
    ]
}

#[test]
fn no_mutated_file_makes_a_reader_panic_or_allocate_without_bound() {
    let fixtures = fixtures();
    let work = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0xf022);
    let mut panics = Vec::new();
    let mut total = 0;
    // Caught panics say where they happened, without a backtrace each.
    static LAST: std::sync::Mutex<String> = std::sync::Mutex::new(String::new());
    std::panic::set_hook(Box::new(|info| {
        *LAST.lock().unwrap_or_else(|e| e.into_inner()) = info.to_string();
    }));
    for target in targets(&fixtures) {
        (target.read)(&target.fixture)
            .unwrap_or_else(|e| panic!("{}: the pristine fixture fails: {e:#}", target.name));
        let pristine = std::fs::read(target.fixture.join(target.file)).unwrap();
        for case in 0..cases() {
            let dir = work.path().join(format!("case-{total}"));
            copy_tree(&target.fixture, &dir);
            let mutated = (target.mutate)(&pristine, &mut rng);
            std::fs::write(dir.join(target.file), &mutated).unwrap();
            if catch_unwind(AssertUnwindSafe(|| (target.read)(&dir))).is_err() {
                let kept = work.path().join(format!("panic-{total}"));
                std::fs::write(&kept, &mutated).unwrap();
                let last = LAST.lock().unwrap_or_else(|e| e.into_inner()).clone();
                panics.push(format!("{} case {case}: {last}", target.name));
            }
            std::fs::remove_dir_all(&dir).unwrap();
            total += 1;
        }
    }
    let _ = std::panic::take_hook();
    let peak = PEAK.load(Ordering::Relaxed);
    println!(
        "{total} cases, {} panics, peak live heap {} MB",
        panics.len(),
        peak >> 20
    );
    assert!(
        panics.is_empty(),
        "{} of {total} cases panicked:\n{}",
        panics.len(),
        panics.join("\n")
    );
    assert!(peak < ALLOCATION_LIMIT, "peak live heap {peak} bytes");
}
