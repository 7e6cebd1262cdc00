//! The weak-supervision matrix's report: its finished rows as `results.json` (one object per
//! row), `results.md` (the table, then success per family) and two plots, `matrix.png`
//! (success under each instruction, per row) and `label-curve.png` (success against the
//! labeled fraction, beside the paper's language curve).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use groot_core::atomic::write_atomic;
use groot_core::env::tabletop::tasks::Family;
use image::RgbImage;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use tiny_skia::{Color, Paint, Pixmap, Rect, Transform};

use crate::plot::{COLOURS, stroke, to_rgb};
use crate::text;

/// The instructions a row is evaluated under, as `groot eval --json` names them, and as the
/// table heads them.
const CONDITIONS: [(&str, &str); 4] = [
    ("text", "text"),
    ("video", "video"),
    ("video_curated", "video (curated)"),
    ("none", "none"),
];

/// The paper's text success against the labeled fraction on Language Table (its figure of
/// labeled trajectories).
const PAPER_LABEL_CURVE: [(f64, f64); 4] = [(0.0, 0.10), (0.25, 0.65), (0.5, 0.82), (0.8, 0.83)];

/// Each row's results, in its folder of the experiment's output.
pub const ROW_FILE: &str = "row.json";

/// A finished row's results: what `row.json` holds.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RowResult {
    pub name: String,
    pub objective: String,
    pub label_fraction: f64,
    pub heads: bool,
    pub about: String,
    /// Optimiser steps trained.
    pub steps: usize,
    /// Segments trained on.
    pub segments: u64,
    /// Seconds spent in training steps, over all resumptions (validation passes and
    /// checkpoints not counted).
    pub train_seconds: f64,
    /// The commands that make the row from nothing: the new run's `groot train`, then
    /// `groot eval` and `groot embed`.
    pub commands: Vec<String>,
    /// What this measurement ran, with wall-clock seconds (a run resumed here shows its
    /// `--resume`; one trained earlier shows no training).
    #[serde(default)]
    pub ran: Vec<Timed>,
    /// `groot eval --json`.
    pub eval: serde_json::Value,
    /// The last held-out validation line (BC under posterior, prior, sentence; KL, R;
    /// KL(text || posterior)).
    pub held_out: serde_json::Value,
    /// `groot embed --json`: a video's nearest sentence.
    pub retrieval: serde_json::Value,
}

/// A row's results, if it has been measured.
pub fn read_row(path: &Path) -> anyhow::Result<Option<RowResult>> {
    match std::fs::read(path) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map(Some)
            .with_context(|| format!("{}: not a row's results", path.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("{}: cannot read", path.display())),
    }
}

/// One command as a measurement ran it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Timed {
    /// `groot ...`.
    pub command: String,
    /// Wall-clock seconds.
    pub seconds: f64,
}

/// Writes the report of the finished rows `results` into `out`.
pub fn write(out: &Path, results: &[RowResult]) -> anyhow::Result<()> {
    if results.is_empty() {
        println!("{}: no row is finished yet; no report", out.display());
        return Ok(());
    }
    let rows_json: Vec<Value> = results.iter().map(columns).collect();
    write_atomic(
        &out.join("results.json"),
        &serde_json::to_vec_pretty(&rows_json)?,
    )?;
    write_atomic(&out.join("results.md"), markdown(&rows_json).as_bytes())?;
    save_png(&out.join("matrix.png"), &matrix_plot(&rows_json))?;
    save_png(&out.join("label-curve.png"), &label_curve_plot(&rows_json))?;
    println!(
        "{} rows in {}: results.json, results.md, matrix.png, label-curve.png",
        results.len(),
        out.display()
    );
    Ok(())
}

fn save_png(path: &Path, image: &RgbImage) -> anyhow::Result<()> {
    let mut bytes = Vec::new();
    image.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )?;
    write_atomic(path, &bytes)
}

/// A cell of `groot eval --json` as {mean, se}.
fn cell(v: &Value) -> Value {
    json!({"mean": v["mean"], "se": v["standard_error"]})
}

/// One row's columns, flat: what the table and the plots read.
fn columns(r: &RowResult) -> Value {
    let mut row = json!({
        "name": r.name,
        "objective": r.objective,
        "label_fraction": r.label_fraction,
        "heads": r.heads,
        "about": r.about,
        "steps": r.steps,
        "segments": r.segments,
        "train_hours": r.train_seconds / 3600.0,
        "bc_posterior": r.held_out["bc"],
        "bc_prior": r.held_out["bc_prior"],
        "bc_sentence": r.held_out["bc_text"],
        "kl": r.held_out["kl"],
        "r": r.held_out["r"],
        "kl_text_video": r.held_out["kl_text"],
        "retrieval_family": r.retrieval["family_top1"],
        "retrieval_chance": r.retrieval["family_chance"],
    });
    for (key, _) in CONDITIONS {
        let c = &r.eval[key];
        let families: serde_json::Map<String, Value> = Family::ALL
            .iter()
            .map(|f| (f.name().to_string(), cell(&c[f.name()])))
            .collect();
        row[key] = json!({
            "overall": cell(&c["overall"]),
            "families": families,
            "named_block": cell(&c["named_block"]["overall"]),
        });
    }
    row
}

fn percent(c: &Value) -> String {
    match (c["mean"].as_f64(), c["se"].as_f64()) {
        (Some(m), Some(se)) => format!("{:.1} ± {:.1}", 100.0 * m, 100.0 * se),
        _ => "–".into(),
    }
}

fn number(v: &Value, decimals: usize) -> String {
    v.as_f64().map_or("–".into(), |x| format!("{x:.decimals$}"))
}

/// The table: success under each instruction (mean ± s.e. over the seeds, %), the
/// named-block rate, held-out BC, KL, R, retrieval and KL(text || video); then success per
/// family under text and under video.
fn markdown(rows: &[Value]) -> String {
    let mut s = String::new();
    s.push_str("| row | labels | heads | text | video | video (curated) | none | named block (text) | BC posterior / prior / sentence | KL | R | retrieval (chance) | KL(text ‖ video) | hours |\n");
    s.push_str("|---|---:|:-:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {:.0}% | {} | {} | {} | {} | {} | {} | {} / {} / {} | {} | {} | {} ({}) | {} | {} |",
            r["name"].as_str().unwrap_or("?"),
            100.0 * r["label_fraction"].as_f64().unwrap_or(0.0),
            if r["heads"].as_bool() == Some(true) {
                "yes"
            } else {
                "no"
            },
            percent(&r["text"]["overall"]),
            percent(&r["video"]["overall"]),
            percent(&r["video_curated"]["overall"]),
            percent(&r["none"]["overall"]),
            percent(&r["text"]["named_block"]),
            number(&r["bc_posterior"], 3),
            number(&r["bc_prior"], 3),
            number(&r["bc_sentence"], 3),
            number(&r["kl"], 1),
            number(&r["r"], 2),
            number(&r["retrieval_family"].as_f64().map(|x| 100.0 * x).into(), 1),
            number(&r["retrieval_chance"].as_f64().map(|x| 100.0 * x).into(), 1),
            number(&r["kl_text_video"], 1),
            number(&r["train_hours"], 2),
        );
    }
    for (key, head) in [("text", "text"), ("video", "video (random references)")] {
        let _ = write!(s, "\nSuccess per family, {head} (%):\n\n| row |");
        for f in Family::ALL {
            let _ = write!(s, " {} |", f.name());
        }
        s.push('\n');
        s.push_str("|---|");
        s.push_str(&"---:|".repeat(Family::ALL.len()));
        s.push('\n');
        for r in rows {
            let _ = write!(s, "| {} |", r["name"].as_str().unwrap_or("?"));
            for f in Family::ALL {
                let _ = write!(s, " {} |", percent(&r[key]["families"][f.name()]));
            }
            s.push('\n');
        }
    }
    s
}

const W: u32 = 1100;
const H: u32 = 480;
const LEFT: f32 = 70.0;
const TOP: f32 = 50.0;
const BOTTOM: f32 = 120.0;

fn rect(pixmap: &mut Pixmap, (x0, y0, x1, y1): (f32, f32, f32, f32), colour: [u8; 3]) {
    let Some(r) = Rect::from_ltrb(x0, y0.min(y1), x1, y0.max(y1)) else {
        return;
    };
    let mut paint = Paint::default();
    paint.set_color_rgba8(colour[0], colour[1], colour[2], 255);
    pixmap.fill_rect(r, &paint, Transform::identity(), None);
}

/// The success axis from 0 to 100% with grid lines every 20.
fn axis(pixmap: &mut Pixmap, labels: &mut Vec<(String, f32, f32)>, y: &dyn Fn(f64) -> f32) {
    for k in 0..=5 {
        let v = 0.2 * k as f64;
        stroke(
            pixmap,
            &[(LEFT, y(v)), (W as f32 - 20.0, y(v))],
            [220, 220, 220],
            1.0,
            255,
        );
        labels.push((format!("{:.0}%", 100.0 * v), 20.0, y(v) - 8.0));
    }
}

/// Success under each instruction, one group of bars per row, with ± one standard error.
fn matrix_plot(rows: &[Value]) -> RgbImage {
    let mut pixmap = Pixmap::new(W, H).expect("non-zero size");
    pixmap.fill(Color::WHITE);
    let y1 = H as f32 - BOTTOM;
    let y = |v: f64| y1 - (y1 - TOP) * v.clamp(0.0, 1.0) as f32;
    let mut labels = vec![(
        "success on held-out layouts (mean ± s.e. over seeds)".to_string(),
        LEFT,
        12.0,
    )];
    axis(&mut pixmap, &mut labels, &y);
    let group = (W as f32 - LEFT - 20.0) / rows.len().max(1) as f32;
    let bar = group * 0.8 / CONDITIONS.len() as f32;
    for (i, r) in rows.iter().enumerate() {
        let x0 = LEFT + group * i as f32 + group * 0.1;
        for (k, (key, _)) in CONDITIONS.iter().enumerate() {
            let c = &r[*key]["overall"];
            let (Some(m), Some(se)) = (c["mean"].as_f64(), c["se"].as_f64()) else {
                continue;
            };
            let x = x0 + bar * k as f32;
            rect(&mut pixmap, (x, y(0.0), x + bar - 2.0, y(m)), COLOURS[k]);
            let mid = x + bar / 2.0 - 1.0;
            stroke(
                &mut pixmap,
                &[(mid, y(m - se)), (mid, y(m + se))],
                [40, 40, 40],
                1.5,
                255,
            );
        }
        let name = r["name"].as_str().unwrap_or("?").to_string();
        labels.push((name, x0, y1 + 8.0 + 16.0 * (i % 2) as f32));
    }
    for k in 0..CONDITIONS.len() {
        let (x, y) = (LEFT + 180.0 * k as f32, H as f32 - 38.0);
        rect(&mut pixmap, (x, y, x + 12.0, y + 12.0), COLOURS[k]);
    }
    let mut image = to_rgb(&pixmap);
    for (k, (_, head)) in CONDITIONS.iter().enumerate() {
        let x = LEFT + 180.0 * k as f32 + 18.0;
        text::draw(&mut image, head, x, H as f32 - 40.0, 15.0, COLOURS[k]);
    }
    for (s, x, yy) in labels {
        text::draw(&mut image, &s, x, yy, 14.0, [60, 60, 60]);
    }
    image
}

/// Success against the labeled fraction: each condition a line over the GROOT-2 rows with
/// the heads, the rows without them as open marks, the paper's text curve in grey.
fn label_curve_plot(rows: &[Value]) -> RgbImage {
    let mut pixmap = Pixmap::new(W, H).expect("non-zero size");
    pixmap.fill(Color::WHITE);
    let (x1, y1) = (W as f32 - 40.0, H as f32 - BOTTOM);
    let x = |f: f64| LEFT + (x1 - LEFT) * f as f32;
    let y = |v: f64| y1 - (y1 - TOP) * v.clamp(0.0, 1.0) as f32;
    let mut labels = vec![(
        "GROOT-2 success against the labeled fraction (lines: with the heads; squares: without)"
            .to_string(),
        LEFT,
        12.0,
    )];
    axis(&mut pixmap, &mut labels, &y);
    for f in [0.0, 0.1, 0.25, 0.5, 0.8, 1.0] {
        labels.push((format!("{:.0}%", 100.0 * f), x(f) - 12.0, y1 + 8.0));
    }
    let paper: Vec<(f32, f32)> = PAPER_LABEL_CURVE
        .iter()
        .map(|&(f, v)| (x(f), y(v)))
        .collect();
    stroke(&mut pixmap, &paper, [150, 150, 150], 2.0, 255);
    let full: Vec<&Value> = rows.iter().filter(|r| r["objective"] == "full").collect();
    for (k, (key, _)) in CONDITIONS.iter().enumerate() {
        let point = |r: &Value| {
            let c = &r[*key]["overall"];
            Some((
                r["label_fraction"].as_f64()?,
                c["mean"].as_f64()?,
                c["se"].as_f64()?,
            ))
        };
        let mut line: Vec<(f64, f64, f64)> = full
            .iter()
            .filter(|r| r["heads"] == true)
            .filter_map(|r| point(r))
            .collect();
        line.sort_by(|a, b| a.0.total_cmp(&b.0));
        let px: Vec<(f32, f32)> = line.iter().map(|&(f, m, _)| (x(f), y(m))).collect();
        stroke(&mut pixmap, &px, COLOURS[k], 2.5, 255);
        for &(f, m, se) in &line {
            stroke(
                &mut pixmap,
                &[(x(f), y(m - se)), (x(f), y(m + se))],
                COLOURS[k],
                1.5,
                255,
            );
        }
        for (f, m, se) in full
            .iter()
            .filter(|r| r["heads"] == false)
            .filter_map(|r| point(r))
        {
            let (cx, cy) = (x(f) + 6.0, y(m));
            let square = [
                (cx - 5.0, cy - 5.0),
                (cx + 5.0, cy - 5.0),
                (cx + 5.0, cy + 5.0),
                (cx - 5.0, cy + 5.0),
                (cx - 5.0, cy - 5.0),
            ];
            stroke(&mut pixmap, &square, COLOURS[k], 2.0, 255);
            stroke(
                &mut pixmap,
                &[(cx, y(m - se)), (cx, y(m + se))],
                COLOURS[k],
                1.0,
                255,
            );
        }
    }
    let mut image = to_rgb(&pixmap);
    for (k, (_, head)) in CONDITIONS.iter().enumerate() {
        let xx = LEFT + 160.0 * k as f32;
        text::draw(
            &mut image,
            &format!("— {head}"),
            xx,
            H as f32 - 60.0,
            15.0,
            COLOURS[k],
        );
    }
    let paper_label = "— the paper's Language Table, text (0% 10, 25% 65, 50% 82, 80% 83)";
    text::draw(
        &mut image,
        paper_label,
        LEFT,
        H as f32 - 36.0,
        15.0,
        [150, 150, 150],
    );
    text::draw(
        &mut image,
        "labeled fraction",
        x1 - 120.0,
        y1 + 28.0,
        14.0,
        [60, 60, 60],
    );
    for (s, xx, yy) in labels {
        text::draw(&mut image, &s, xx, yy, 14.0, [60, 60, 60]);
    }
    image
}
