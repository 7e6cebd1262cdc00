//! `groot experiment tabletop` and `groot state-policy`, end to end on the tiny config.

use std::path::Path;

mod common;
use common::{groot, ok};

fn generate(dir: &Path) {
    ok(groot(&[
        "gen",
        "tabletop",
        "--episodes",
        "30",
        "--label-fraction",
        "0.5",
        "--seed",
        "5",
        "--image-size",
        "16",
        "--out",
        dir.to_str().unwrap(),
    ]));
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn the_matrix_trains_measures_and_reports_each_row_once() {
    let dir = tempfile::tempdir().unwrap();
    let (data, runs, out) = (
        dir.path().join("d"),
        dir.path().join("runs"),
        dir.path().join("out"),
    );
    generate(&data);
    let args = [
        "experiment",
        "tabletop",
        "--data",
        data.to_str().unwrap(),
        "--runs",
        runs.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--config",
        "tiny",
        "--steps",
        "3",
        "--rows",
        "groot2-50,groot2-0-heads",
        "--episodes",
        "1",
        "--seeds",
        "0",
        "--embed-episodes",
        "4",
    ];
    let printed = ok(groot(&args));
    assert!(printed.contains("2 rows in"), "{printed}");
    let row = json(&out.join("groot2-50/row.json"));
    assert_eq!(row["objective"], "full");
    assert_eq!(row["label_fraction"], 0.5);
    assert_eq!(row["heads"], false);
    assert_eq!(row["steps"], 3);
    let train = row["commands"][0].as_str().unwrap();
    assert!(
        train.contains("--set model.goal_head=false --set model.block_head=false")
            && train.contains("--label-fraction 0.5"),
        "{train}"
    );
    let config = std::fs::read_to_string(out.join("groot2-50/config.toml")).unwrap();
    assert!(config.contains("goal_head = false") && config.contains("block_head = false"));
    let heads = std::fs::read_to_string(out.join("groot2-0-heads/config.toml")).unwrap();
    assert!(heads.contains("label_fraction = 0.0"), "{heads}");
    for condition in ["text", "video", "video_curated", "none"] {
        assert_eq!(
            row["eval"][condition]["overall"]["episodes"], 5,
            "{condition}"
        );
    }
    assert!(row["held_out"]["bc"].as_f64().unwrap() > 0.0);
    assert!(row["retrieval"]["videos"].as_u64().unwrap() > 0);
    let results = json(&out.join("results.json"));
    let names: Vec<&str> = results
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, vec!["groot2-50", "groot2-0-heads"]);
    assert_eq!(results[1]["label_fraction"], 0.0);
    assert_eq!(results[1]["heads"], true);
    let table = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(
        table
            .lines()
            .any(|l| l.starts_with("| groot2-0-heads | 0% | yes |")),
        "{table}"
    );
    for png in ["matrix.png", "label-curve.png"] {
        assert!(image::open(out.join(png)).unwrap().width() > 0);
    }
    let metrics = std::fs::read(runs.join("groot2-50/metrics.jsonl")).unwrap();
    let again = ok(groot(&args));
    assert!(
        again.contains("groot2-50: measured at step 3, kept"),
        "{again}"
    );
    assert_eq!(
        std::fs::read(runs.join("groot2-50/metrics.jsonl")).unwrap(),
        metrics
    );
    assert_eq!(
        row["ran"].as_array().unwrap().len(),
        3,
        "train, eval, embed"
    );
    let more = [
        &args[..10],
        &[
            "--steps",
            "5",
            "--rows",
            "groot2-50",
            "--episodes",
            "1",
            "--seeds",
            "0",
            "--embed-episodes",
            "4",
        ],
    ]
    .concat();
    ok(groot(&more));
    let resumed = json(&out.join("groot2-50/row.json"));
    assert_eq!(resumed["steps"], 5, "resumed to the new step count");
    let first = resumed["ran"][0]["command"].as_str().unwrap();
    assert!(first.ends_with("--resume"), "{first}");
    assert!(
        resumed["commands"][0]
            .as_str()
            .unwrap()
            .contains("--set model.goal_head=false")
    );
}

#[test]
fn an_unknown_row_is_one_line_naming_the_rows() {
    let out = groot(&[
        "experiment",
        "tabletop",
        "--data",
        "x",
        "--runs",
        "r",
        "--out",
        "o",
        "--rows",
        "nope",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("--rows nope") && err.contains("groot2-50"),
        "{err}"
    );
}

#[test]
fn the_state_policy_reports_held_out_bc_and_success_per_history() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("d");
    generate(&data);
    let printed = ok(groot(&[
        "state-policy",
        "--data",
        data.to_str().unwrap(),
        "--config",
        "tiny",
        "--history",
        "0,2",
        "--steps",
        "20",
        "--episodes",
        "1",
        "--seeds",
        "0,1",
        "--json",
    ]));
    let v: serde_json::Value = serde_json::from_str(printed.trim()).unwrap();
    assert!(v["frequency_bc"].as_f64().unwrap() > 0.0);
    for h in ["history_0", "history_2"] {
        let bc = v[h]["held_out_bc"].as_f64().unwrap();
        assert!(bc > 0.0 && bc < 2.0 * 11f64.ln() + 0.5, "{h}: {bc}");
        assert_eq!(v[h]["state"]["overall"]["episodes"], 10, "{h}");
        assert_eq!(
            v[h]["state"]["named_block"]["overall"]["episodes"], 10,
            "{h}"
        );
    }
}

#[test]
fn without_l_lab_is_the_same_run_as_no_labels() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("d");
    generate(&data);
    let metrics = |objective: &str, fraction: &str| {
        let out = dir.path().join(format!("{objective}-{fraction}"));
        ok(groot(&[
            "train",
            "--data",
            data.to_str().unwrap(),
            "--config",
            "tiny",
            "--objective",
            objective,
            "--label-fraction",
            fraction,
            "--steps",
            "3",
            "--out",
            out.to_str().unwrap(),
        ]));
        let text = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
        text.lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v.as_object_mut().unwrap().remove("samples_per_s");
                v
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(metrics("no_l_lab", "0.5"), metrics("full", "0"));
}
