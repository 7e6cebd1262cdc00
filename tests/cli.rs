//! The `groot` binary, driven the way a user drives it.

use std::path::Path;
use std::process::{Command, Output};

mod common;
use common::{groot, one_line_error, stdout};

/// `groot data gif DIR --episode K --out OUT`.
fn gif(dir: &Path, episode: &str, out: &Path) -> Output {
    groot(&[
        "data",
        "gif",
        dir.to_str().unwrap(),
        "--episode",
        episode,
        "--out",
        out.to_str().unwrap(),
    ])
}

fn gen_dataset(dir: &Path, episodes: &str) {
    let out = groot(&[
        "gen",
        "tabletop",
        "--episodes",
        episodes,
        "--label-fraction",
        "0.6",
        "--seed",
        "3",
        "--image-size",
        "32",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn oracle_json_maps_every_family_to_a_rate() {
    let out = groot(&["oracle", "--episodes", "4", "--seed", "0", "--json"]);
    assert!(out.status.success());
    let json: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    let object = json.as_object().unwrap();
    assert_eq!(object.len(), 5);
    for family in [
        "block_to_block",
        "block_to_absolute_location",
        "block_to_relative_location",
        "block_to_block_relative_location",
        "separate",
    ] {
        let rate = object[family].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&rate), "{family}: {rate}");
    }
}

#[test]
fn oracle_table_lists_each_family_and_the_total() {
    let out = groot(&[
        "oracle",
        "--episodes",
        "2",
        "--families",
        "separate,block_to_block",
    ]);
    assert!(out.status.success());
    let text = stdout(&out);
    assert!(
        text.contains("separate") && text.contains("block_to_block") && text.contains("overall"),
        "{text}"
    );
    assert!(!text.contains("block_to_absolute_location"));
}

#[test]
fn gen_then_info_gif_and_verify() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    gen_dataset(&dir, "10");
    let info = groot(&["data", "info", dir.to_str().unwrap()]);
    assert!(info.status.success());
    let text = stdout(&info);
    assert!(
        text.contains("10 episodes") && text.contains("32x32"),
        "{text}"
    );
    assert!(text.contains("labeled: 6 of 10"), "{text}");
    let json = groot(&["data", "info", dir.to_str().unwrap(), "--json"]);
    let summary: serde_json::Value = serde_json::from_str(&stdout(&json)).unwrap();
    assert_eq!(summary["families"].as_array().unwrap().len(), 5);
    assert_eq!(summary["image_width"], 32);

    let clip = tmp.path().join("clip.gif");
    let out = gif(&dir, "2", &clip);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    let length = manifest["episodes"][2]["length"].as_u64().unwrap() as usize;
    let decoder = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        std::fs::File::open(&clip).unwrap(),
    ))
    .unwrap();
    let frames = image::AnimationDecoder::into_frames(decoder)
        .collect_frames()
        .unwrap();
    assert_eq!(frames.len(), length + 1);
    let first = frames[0].buffer();
    assert_eq!(first.width(), 128);
    assert!(first.height() > 128, "the caption goes below the frame");

    let verify = groot(&["data", "verify", dir.to_str().unwrap()]);
    assert!(verify.status.success());
    assert!(stdout(&verify).contains("all 10 episodes replay"));
}

#[test]
fn bad_input_is_one_line_naming_the_problem() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("missing");
    let err = one_line_error(&groot(&["data", "info", missing.to_str().unwrap()]));
    assert!(
        err.contains("missing") && err.contains("no such dataset directory"),
        "{err}"
    );

    let out_dir = tmp.path().join("x");
    let args = |extra: &[&str]| {
        let mut a = vec![
            "gen",
            "tabletop",
            "--episodes",
            "1",
            "--image-size",
            "16",
            "--out",
            out_dir.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        groot(&a)
    };
    let err = one_line_error(&args(&["--label-fraction", "1.5"]));
    assert!(
        err.contains("--label-fraction") && err.contains("outside [0, 1]"),
        "{err}"
    );
    let err = one_line_error(&args(&["--noise", "-1"]));
    assert!(err.contains("'-1'"), "{err}");
    let err = one_line_error(&args(&["--noise=-1"]));
    assert!(
        err.contains("--noise must be a non-negative number"),
        "{err}"
    );
    let err = one_line_error(&args(&["--families", "block_to_block,stacking"]));
    assert!(err.contains("unknown task family 'stacking'"), "{err}");

    std::fs::create_dir(&out_dir).unwrap();
    let err = one_line_error(&args(&[]));
    assert!(
        err.contains("already exists") && err.contains("--force"),
        "{err}"
    );
    assert!(args(&["--force"]).status.success());

    std::fs::write(out_dir.join("manifest.json"), "not json").unwrap();
    let err = one_line_error(&groot(&["data", "info", out_dir.to_str().unwrap()]));
    assert!(
        err.contains("manifest.json") && err.contains("malformed"),
        "{err}"
    );
}

#[test]
fn a_truncated_shard_is_reported_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    gen_dataset(&dir, "2");
    let shard = dir.join("episodes-00000.safetensors");
    let bytes = std::fs::read(&shard).unwrap();
    std::fs::write(&shard, &bytes[..bytes.len() / 2]).unwrap();
    for command in ["info", "verify"] {
        let err = one_line_error(&groot(&["data", command, dir.to_str().unwrap()]));
        assert!(
            err.contains("episodes-00000.safetensors") && err.contains("truncated"),
            "{err}"
        );
    }
    let out = tmp.path().join("x.gif");
    let err = one_line_error(&gif(&dir, "0", &out));
    assert!(err.contains("truncated"), "{err}");
    assert!(!out.exists());
}

#[test]
fn asking_for_an_episode_that_is_not_there_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    gen_dataset(&dir, "2");
    let out = tmp.path().join("x.gif");
    let err = one_line_error(&gif(&dir, "7", &out));
    assert!(err.contains("no episode 7"), "{err}");
}

/// `groot gen` of a tiny dataset with `seed` over `out`, aborted at crash point `crash`.
fn gen_crashing(out: &Path, seed: &str, crash: Option<usize>) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_groot"));
    command.args([
        "gen",
        "tabletop",
        "--episodes",
        "3",
        "--image-size",
        "16",
        "--seed",
        seed,
        "--force",
        "--out",
        out.to_str().unwrap(),
    ]);
    if let Some(n) = crash {
        command.env(groot_core::atomic::CRASH_AT, n.to_string());
    }
    command.output().expect("the groot binary runs")
}

#[test]
fn a_dataset_write_killed_at_any_step_leaves_the_old_or_the_new_one_and_the_next_succeeds() {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("data");
    let seed_of = || {
        groot_core::data::Dataset::open(&out)
            .map(|d| d.manifest().seed)
            .unwrap_or_else(|e| panic!("neither old nor new dataset readable: {e:#}"))
    };
    assert!(gen_crashing(&out, "1", None).status.success());
    let mut crashes = 0;
    for point in 0..50 {
        let run = gen_crashing(&out, "2", Some(point));
        let seed = seed_of();
        if run.status.success() {
            assert_eq!(seed, 2, "a write that ran to the end left the new dataset");
            break;
        }
        crashes += 1;
        assert!(seed == 1 || seed == 2, "seed {seed}");
        // The next write, not killed, succeeds and cleans up after the dead one.
        assert!(gen_crashing(&out, "1", None).status.success());
        assert_eq!(seed_of(), 1);
        let names: Vec<String> = std::fs::read_dir(root.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["data"], "after crash point {point}");
    }
    assert!(
        crashes >= 4,
        "the commit has at least four crash points: {crashes}"
    );
}
