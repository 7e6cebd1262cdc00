//! `groot train`, `groot eval` and `groot plot` on a freshly generated dataset, the way a user
//! runs them: the checkpoint `train` writes is one `Agent` loads and steps.

use std::path::Path;
use std::process::{Command, Output};

mod common;
use common::{groot, ok, one_line_error, p};

#[test]
fn train_resume_eval_and_plot_a_tiny_model() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, run) = (tmp.path().join("data"), tmp.path().join("run"));
    gen_tiny(&data, "10", "5");
    let out = ok(groot(&[
        "train",
        "--data",
        p(&data),
        "--config",
        "tiny",
        "--out",
        p(&run),
        "--steps",
        "4",
    ]));
    assert!(out.contains("4 steps"), "{out}");
    ok(groot(&[
        "train",
        "--data",
        p(&data),
        "--out",
        p(&run),
        "--steps",
        "6",
        "--resume",
    ]));
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let steps: Vec<u64> = metrics
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["step"]
                .as_u64()
                .unwrap()
        })
        .collect();
    assert_eq!(steps, vec![0, 1, 2, 3, 4, 5]);
    for line in metrics.lines() {
        let m: serde_json::Value = serde_json::from_str(line).unwrap();
        for key in ["bc", "kl", "r", "align_nll", "lr", "samples_per_s"] {
            assert!(m[key].is_number(), "{key} missing in {line}");
        }
    }

    // The checkpoint is one an Agent loads and steps.
    let mut agent = groot_core::model::Agent::load(&run).unwrap();
    let dataset = groot_core::data::Dataset::open(&data).unwrap();
    let episode = dataset.episode(0).unwrap();
    let z = agent.encode_text(&episode.record.instruction).unwrap();
    agent.reset(&z.mu).unwrap();
    let d = agent.step(&episode.frame(0)).unwrap();
    assert!((d.probs[0].iter().sum::<f32>() - 1.0).abs() < 1e-4);

    for instruction in ["text", "video"] {
        let json = ok(groot(&[
            "eval",
            "--ckpt",
            p(&run),
            "--instruction",
            instruction,
            "--episodes",
            "1",
            "--json",
        ]));
        let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
        for key in ["block_to_block", "separate", "overall"] {
            let rate = v[instruction][key]["mean"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&rate), "{key}: {rate}");
        }
    }
    ok(groot(&["plot", p(&run)]));
    let png = image::open(run.join("curves.png")).unwrap();
    assert!(png.width() > 500 && png.height() > 500);
}

#[test]
fn bad_training_input_is_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    ok(groot(&[
        "gen",
        "tabletop",
        "--episodes",
        "4",
        "--image-size",
        "32",
        "--out",
        p(&data),
    ]));
    let run = tmp.path().join("run");
    let e = one_line_error(&groot(&["train", "--data", p(&data), "--out", p(&run)]));
    assert!(e.contains("--config"), "{e}");
    let e = one_line_error(&groot(&[
        "train",
        "--data",
        p(&data),
        "--config",
        "tiny",
        "--out",
        p(&run),
        "--steps",
        "1",
    ]));
    assert!(e.contains("32x32") && e.contains("image_size"), "{e}");
    let bad = tmp.path().join("bad.toml");
    std::fs::write(&bad, "[model]\nimage_size = 16\n").unwrap();
    let e = one_line_error(&groot(&[
        "train",
        "--data",
        p(&data),
        "--config",
        p(&bad),
        "--out",
        p(&run),
    ]));
    assert!(e.contains("bad.toml"), "{e}");
    let e = one_line_error(&groot(&["eval", "--ckpt", p(&tmp.path().join("none"))]));
    assert!(e.contains("--ckpt") && e.contains("none"), "{e}");
    let e = one_line_error(&groot(&[
        "train",
        "--data",
        p(&data),
        "--config",
        "tiny",
        "--out",
        p(&run),
        "--label-fraction",
        "2",
    ]));
    assert!(e.contains("--label-fraction"), "{e}");
}

#[test]
fn an_exported_half_precision_run_loads_and_a_slice_keeps_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, run, small) = (
        tmp.path().join("data"),
        tmp.path().join("run"),
        tmp.path().join("small"),
    );
    ok(groot(&[
        "gen",
        "tabletop",
        "--episodes",
        "10",
        "--image-size",
        "16",
        "--label-fraction",
        "0.5",
        "--out",
        p(&data),
    ]));
    ok(groot(&[
        "train",
        "--data",
        p(&data),
        "--config",
        "tiny",
        "--out",
        p(&run),
        "--steps",
        "2",
    ]));
    let half = tmp.path().join("half");
    // As if killed after logging steps past the checkpoint: those are not exported.
    let metrics = run.join("metrics.jsonl");
    let logged = std::fs::read_to_string(&metrics).unwrap();
    std::fs::write(
        &metrics,
        format!(
            "{logged}{}\n",
            logged
                .lines()
                .last()
                .unwrap()
                .replacen("\"step\":1", "\"step\":2", 1)
        ),
    )
    .unwrap();
    assert!(run.join("checkpoint/optimizer.safetensors").is_file());
    ok(groot(&["export", p(&run), "--out", p(&half), "--half"]));
    assert!(!half.join("checkpoint/optimizer.safetensors").exists());
    let exported = std::fs::read_to_string(half.join("metrics.jsonl")).unwrap();
    assert_eq!(
        exported.lines().count(),
        2,
        "only the steps the checkpoint has seen: {exported}"
    );
    let full_size = std::fs::metadata(run.join("checkpoint/model.safetensors"))
        .unwrap()
        .len();
    let half_size = std::fs::metadata(half.join("checkpoint/model.safetensors"))
        .unwrap()
        .len();
    assert!(
        half_size * 10 < full_size * 6,
        "f16 weights: {half_size} vs {full_size} bytes"
    );
    let (a, b) = (
        groot_core::model::Agent::load(&run).unwrap(),
        groot_core::model::Agent::load(&half).unwrap(),
    );
    let (za, zb) = (
        a.encode_text("push the red moon left").unwrap(),
        b.encode_text("push the red moon left").unwrap(),
    );
    let worst = za
        .mu
        .iter()
        .zip(&zb.mu)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 0.05, "f16 weights change z by {worst}");

    ok(groot(&[
        "data",
        "slice",
        p(&data),
        "--episodes",
        "4",
        "--out",
        p(&small),
    ]));
    ok(groot(&["data", "verify", p(&small)]));
    let (big, cut) = (
        groot_core::data::Dataset::open(&data).unwrap(),
        groot_core::data::Dataset::open(&small).unwrap(),
    );
    assert_eq!(cut.len(), 4);
    for i in 0..4 {
        let (x, y) = (&big.manifest().episodes[i], &cut.manifest().episodes[i]);
        assert_eq!(
            (x.labeled, &x.instruction, x.length),
            (y.labeled, &y.instruction, y.length)
        );
    }
    let summary = ok(groot(&["spectrum", "--ckpt", p(&run), "--data", p(&small)]));
    assert!(
        summary.contains("labeled") && summary.contains("nats per action"),
        "{summary}"
    );

    // A slice of held-out and trained-on episodes remembers which is which.
    let held = groot_core::run::HeldOut::read(&run).unwrap().unwrap();
    assert!(!held.validation.is_empty());
    let mixed = small.with_file_name("mixed");
    ok(groot(&[
        "data",
        "slice",
        p(&data),
        "--episodes",
        "1",
        "--held-out-of",
        p(&run),
        "--trained-episodes",
        "2",
        "--out",
        p(&mixed),
    ]));
    let mixed = groot_core::data::Dataset::open(&mixed).unwrap();
    let source = mixed.manifest().source.clone().unwrap();
    assert_eq!(source.episodes[0], held.validation[0]);
    let trained: Vec<Option<bool>> = (0..3).map(|k| held.trained_on(&mixed, k)).collect();
    assert_eq!(trained, [Some(false), Some(true), Some(true)]);
    assert_eq!(held.trained_on(&big, held.validation[0]), Some(false));
    assert_eq!(
        held.trained_on(&cut, 0),
        Some(!held.validation.contains(&0)),
        "a plain slice"
    );
    let other = small.with_file_name("other-data");
    gen_tiny(&other, "3", "5");
    let other = groot_core::data::Dataset::open(&other).unwrap();
    assert_eq!(
        held.trained_on(&other, 0),
        None,
        "another dataset says nothing"
    );
}

fn log_lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// `groot gen` of `episodes` 16x16 episodes of `seed` into `out`.
fn gen_tiny(out: &Path, episodes: &str, seed: &str) {
    ok(groot(&[
        "gen",
        "tabletop",
        "--episodes",
        episodes,
        "--image-size",
        "16",
        "--seed",
        seed,
        "--out",
        p(out),
    ]));
}

#[test]
fn a_run_holds_out_episodes_and_logs_validation_that_resumes_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, run) = (tmp.path().join("data"), tmp.path().join("run"));
    gen_tiny(&data, "15", "6");
    let train = ["train", "--data", p(&data), "--out", p(&run)];
    ok(groot(
        &[&train[..], &["--config", "tiny", "--steps", "4"]].concat(),
    ));
    ok(groot(&[&train[..], &["--steps", "6", "--resume"]].concat()));
    let held: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("validation.json")).unwrap())
            .unwrap();
    let held: Vec<u64> = held["validation"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(held.len(), 3, "a fifth of 15 episodes");
    let lines = log_lines(&run.join("validation.jsonl"));
    let at: Vec<(u64, &str)> = lines
        .iter()
        .map(|l| (l["step"].as_u64().unwrap(), l["split"].as_str().unwrap()))
        .collect();
    // Every 3 steps and at the end of each invocation; the resumed run dropped nothing
    // and repeated nothing.
    let expected = [2, 2, 3, 3, 5, 5];
    assert_eq!(at.iter().map(|a| a.0).collect::<Vec<_>>(), expected);
    assert!(at.iter().step_by(2).all(|a| a.1 == "validation"));
    for l in &lines {
        let all = &l["all"];
        for key in [
            "bc",
            "bc_prior",
            "bc_shuffled",
            "bc_text",
            "bc_text_shuffled",
            "bc_first",
            "kl",
            "kl_text",
        ] {
            let v = all[key].as_f64().unwrap();
            assert!(v.is_finite() && v >= 0.0, "{key} = {v}");
        }
    }
    // Validation covers every step of the held-out episodes, in 8-step segments (tiny.toml).
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("manifest.json")).unwrap())
            .unwrap();
    let length = |e: u64| manifest["episodes"][e as usize]["length"].as_u64().unwrap();
    let segment = 8;
    let expected: u64 = held.iter().map(|&e| length(e).div_ceil(segment)).sum();
    for l in lines.iter().filter(|l| l["split"] == "validation") {
        assert_eq!(l["all"]["segments"].as_u64().unwrap(), expected);
    }
    // `groot spectrum` scores the held-out episodes by default and says so.
    let out = ok(groot(&["spectrum", "--ckpt", p(&run)]));
    assert!(out.contains("3 held-out episodes"), "{out}");
    assert!(out.contains("prior") && out.contains("shuffled"), "{out}");
    // A full run is read against its learned prior, not N(0, I).
    assert!(out.contains("the learned first-frame prior"), "{out}");
    let json = ok(groot(&["spectrum", "--ckpt", p(&run), "--json"]));
    let mut steps = std::collections::BTreeMap::<u64, Vec<(u64, u64)>>::new();
    for line in json.lines() {
        let point: serde_json::Value = serde_json::from_str(line).unwrap();
        let field = |k: &str| point[k].as_u64().unwrap();
        steps
            .entry(field("episode"))
            .or_default()
            .push((field("start"), field("len")));
    }
    assert_eq!(steps.keys().copied().collect::<Vec<_>>(), held);
    for (episode, mut segments) in steps {
        segments.sort();
        let mut next = 0;
        for (start, len) in segments {
            assert_eq!(start, next, "episode {episode}: segments tile it");
            next = start + len;
        }
        assert_eq!(
            next,
            length(episode),
            "episode {episode}: every step scored"
        );
    }
    ok(groot(&["plot", p(&run)]));
}

/// `groot train` with `args`, aborted at crash point `crash` when given.
fn train_crashing(args: &[&str], crash: Option<usize>) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_groot"));
    command.arg("train").args(args);
    if let Some(n) = crash {
        command.env(groot_core::atomic::CRASH_AT, n.to_string());
    }
    command.output().expect("the groot binary runs")
}

#[test]
fn a_run_killed_at_any_write_resumes_to_the_same_complete_log() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, config) = (tmp.path().join("data"), tmp.path().join("every.toml"));
    gen_tiny(&data, "10", "3");
    let tiny = include_str!("../assets/configs/tiny.toml")
        .replace("checkpoint_every = 5", "checkpoint_every = 1")
        .replace("val_every = 3", "val_every = 1");
    std::fs::write(&config, tiny).unwrap();
    let steps_logged = |run: &Path| -> Vec<u64> {
        log_lines(&run.join("metrics.jsonl"))
            .iter()
            .map(|l| l["step"].as_u64().unwrap())
            .collect()
    };
    let mut crashes = 0;
    for point in 0..200 {
        let run = tmp.path().join(format!("run{point}"));
        let common = ["--data", p(&data), "--out", p(&run), "--steps", "2"];
        let fresh = [&common[..], &["--config", p(&config)]].concat();
        if train_crashing(&fresh, Some(point)).status.success() {
            assert_eq!(steps_logged(&run), [0, 1]);
            break;
        }
        crashes += 1;
        // What a user does next: resume; where the run never got its config, start it again.
        let resume = [&common[..], &["--resume"]].concat();
        let resumed = train_crashing(&resume, None);
        if !resumed.status.success() {
            one_line_error(&resumed);
            ok(train_crashing(&fresh, None));
        }
        assert_eq!(steps_logged(&run), [0, 1], "after crash point {point}");
        let state: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(run.join("checkpoint/state.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(state["step"], 2, "after crash point {point}");
        let leftovers: Vec<String> = std::fs::read_dir(&run)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.') || n.ends_with(".partial"))
            .collect();
        assert!(
            leftovers.is_empty(),
            "after crash point {point}: {leftovers:?}"
        );
    }
    assert!(
        crashes >= 10,
        "every checkpoint is a commit: {crashes} crash points"
    );
}

/// An Atari evaluation's JSON as `groot eval --json` prints it: two targets, two rollouts.
fn return_columns() -> serde_json::Value {
    let rows = |lo: f64, hi: f64| {
        serde_json::json!([
            {"target": -1.0, "returns": [1.0, 2.0], "normalised": [lo, lo + 0.1]},
            {"target": 1.0, "returns": [5.0, 6.0], "normalised": [hi, hi + 0.1]},
        ])
    };
    serde_json::json!([
        {"instruction": "return", "games": [
            {"game": "breakout", "targets": rows(-0.8, 0.9), "spearman": 0.89},
            {"game": "pong", "targets": rows(0.2, -0.3), "spearman": -0.89},
        ]},
        {"instruction": "none", "games": [
            {"game": "breakout", "targets": [{"target": null, "returns": [1.0], "normalised": [-0.5]}], "spearman": null},
            {"game": "pong", "targets": [{"target": null, "returns": [1.0], "normalised": [0.0]}], "spearman": null},
        ]},
    ])
}

#[test]
fn return_evaluations_plot_and_tabulate_from_their_json() {
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("wsl.json");
    std::fs::write(&json, return_columns().to_string()).unwrap();
    let png = tmp.path().join("returns.png");
    let spec = format!("wsl={}", p(&json));
    let out = ok(groot(&["plot", "--returns", &spec, "--out", p(&png)]));
    assert!(
        out.contains("| breakout | +1.0 | +0.95 ± 0.05 | -0.50 ± 0.00 |"),
        "{out}"
    );
    // Each target's two rollouts never overlap the other's: resampled, the correlation
    // is -1 (a draw of tied values) to -0.89 (the rollouts as they are).
    assert!(
        out.contains("| pong | Spearman | -0.89 [-1.00, -0.89] | — |"),
        "{out}"
    );
    let image = image::open(&png).unwrap().to_rgb8();
    assert_eq!(image.width(), 760, "two panels a row");
    let blue = image.pixels().filter(|p| p.0 == [31, 119, 180]).count();
    assert!(blue > 200, "the return line is drawn ({blue} pixels)");
    std::fs::write(&json, "[{\"instruction\": \"return\"}]").unwrap();
    let e = one_line_error(&groot(&["plot", "--returns", &spec]));
    assert!(
        e.contains(p(&json)) && e.contains("groot eval --json"),
        "{e}"
    );
    let e = one_line_error(&groot(&["plot", "--returns", p(&json)]));
    assert!(e.contains("NAME=FILE"), "{e}");
}

#[test]
fn an_unknown_objective_is_named_in_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let args = [
        "train",
        "--data",
        "x",
        "--config",
        "tiny",
        "--objective",
        "bogus",
    ];
    let e = one_line_error(&groot(&[&args[..], &["--out", p(&run)]].concat()));
    assert!(
        e.contains("--objective bogus") && e.contains("self_supervised"),
        "{e}"
    );
}

#[test]
fn an_atari_flag_on_a_tabletop_run_is_named_not_ignored() {
    let demo = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/demo/run");
    for flag in [
        ["--rollouts", "5"],
        ["--target", "0.5"],
        ["--max-steps", "9"],
    ] {
        let e = one_line_error(&groot(&["eval", "--ckpt", demo, flag[0], flag[1]]));
        assert!(e.contains(flag[0]) && e.contains("Atari runs"), "{e}");
    }
}
