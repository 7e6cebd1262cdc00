//! Training curves drawn to a PNG: from metrics.jsonl BC per action, KL, R = BC/(BC+KL) and
//! the alignment NLL against the step, one colour per run, raw values faint under a moving
//! average; from validation.jsonl held-out against training BC, and held-out BC under the
//! posterior, the prior, a shuffled z and the sentence.

use image::RgbImage;
use tiny_skia::{Color, Paint, PathBuilder, Pixmap, Stroke, Transform};

use crate::text;
use groot_core::train::spectrum::SpectrumSummary;
use groot_core::train::{StepMetrics, ValidationLine};

const PANEL_W: u32 = 520;
const PANEL_H: u32 = 300;
const MARGIN_L: f32 = 64.0;
const MARGIN_R: f32 = 16.0;
const MARGIN_T: f32 = 34.0;
const MARGIN_B: f32 = 34.0;
const TITLE_H: u32 = 40;
/// Run colours, in order.
pub(crate) const COLOURS: [[u8; 3]; 6] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [148, 103, 189],
    [255, 127, 14],
    [23, 190, 207],
];

/// One quantity of metrics.jsonl to plot.
struct Series {
    title: &'static str,
    value: fn(&StepMetrics) -> Option<f32>,
}

const SERIES: [Series; 4] = [
    Series {
        title: "BC per action, training batches (nats)",
        value: |m| Some(m.bc_per_step),
    },
    Series {
        title: "KL(posterior || prior) (nats)",
        value: |m| m.kl,
    },
    Series {
        title: "R = BC / (BC + KL)",
        value: |m| m.r,
    },
    Series {
        title: "alignment NLL (nats)",
        value: |m| m.align_nll,
    },
];

/// The z each held-out BC is measured under, with its colour in the baselines panel.
const BASELINES: [(&str, [u8; 3], fn(&SpectrumSummary) -> f32); 5] = [
    ("posterior", [31, 119, 180], |s| s.bc),
    ("prior", [214, 39, 40], |s| s.bc_prior),
    ("shuffled z", [127, 127, 127], |s| s.bc_shuffled),
    ("sentence", [44, 160, 44], |s| s.bc_text),
    ("shuffled sentence", [148, 103, 189], |s| s.bc_text_shuffled),
];

/// One run's logs.
pub struct RunLogs {
    /// Shown in the legend.
    pub name: String,
    /// metrics.jsonl.
    pub metrics: Vec<StepMetrics>,
    /// validation.jsonl (empty for runs without validation).
    pub validation: Vec<ValidationLine>,
}

/// One polyline of a panel.
struct Line {
    colour: [u8; 3],
    points: Vec<(f32, f32)>,
    /// Raw values faint under a moving average (noisy per-batch series), or one solid line.
    smooth: bool,
    width: f32,
}

/// Draws the curves of `runs` into one image: four panels of training metrics and, below,
/// held-out against training BC and the first run's held-out BC under each z.
pub fn curves(runs: &[RunLogs]) -> RgbImage {
    let (w, h) = (2 * PANEL_W, 3 * PANEL_H + TITLE_H);
    let mut pixmap = Pixmap::new(w, h).expect("non-zero size");
    pixmap.fill(Color::WHITE);
    let mut labels = Vec::new();
    let origin = |i: u32| ((i % 2) * PANEL_W, TITLE_H + (i / 2) * PANEL_H);
    for (i, series) in SERIES.iter().enumerate() {
        let lines = runs
            .iter()
            .enumerate()
            .map(|(r, run)| Line {
                colour: COLOURS[r % COLOURS.len()],
                points: run
                    .metrics
                    .iter()
                    .filter_map(|m| (series.value)(m).map(|v| (m.step as f32, v)))
                    .collect(),
                smooth: true,
                width: 2.0,
            })
            .collect();
        labels.extend(panel(&mut pixmap, origin(i as u32), series.title, lines));
    }
    labels.extend(panel(
        &mut pixmap,
        origin(4),
        "BC per action, held-out (thick) / training (thin)",
        held_out_against_training(runs),
    ));
    let title = "held-out BC per action under each z (first run)";
    labels.extend(panel(&mut pixmap, origin(5), title, baselines(runs)));
    let mut image = to_rgb(&pixmap);
    legend(&mut image, runs);
    let (x, y) = (
        PANEL_W as f32 + MARGIN_L + 8.0,
        (TITLE_H + 2 * PANEL_H) as f32 + MARGIN_T + 4.0,
    );
    for (k, (name, colour, _)) in BASELINES.iter().enumerate() {
        let (column, row) = ((k % 3) as f32, (k / 3) as f32);
        text::draw(
            &mut image,
            name,
            x + 150.0 * column,
            y + 17.0 * row,
            14.0,
            *colour,
        );
    }
    for (s, x, y, size) in labels {
        text::draw(&mut image, &s, x, y, size, [60, 60, 60]);
    }
    image
}

fn legend(image: &mut RgbImage, runs: &[RunLogs]) {
    let mut x = 12.0;
    for (r, run) in runs.iter().enumerate() {
        let last = run
            .metrics
            .last()
            .map_or(String::new(), |m| format!(" ({} steps)", m.step + 1));
        let label = format!("{}{last}", run.name);
        text::draw(image, &label, x, 10.0, 18.0, COLOURS[r % COLOURS.len()]);
        x += 14.0 + 9.0 * label.len() as f32;
    }
}

fn validation_points(
    run: &RunLogs,
    split: &str,
    value: fn(&SpectrumSummary) -> f32,
) -> Vec<(f32, f32)> {
    run.validation
        .iter()
        .filter(|v| v.split == split)
        .map(|v| (v.step as f32, value(&v.all)))
        .collect()
}

fn held_out_against_training(runs: &[RunLogs]) -> Vec<Line> {
    let mut lines = Vec::new();
    for (r, run) in runs.iter().enumerate() {
        for (split, width) in [("validation", 2.5), ("training", 1.0)] {
            lines.push(Line {
                colour: COLOURS[r % COLOURS.len()],
                points: validation_points(run, split, |s| s.bc),
                smooth: false,
                width,
            });
        }
    }
    lines
}

fn baselines(runs: &[RunLogs]) -> Vec<Line> {
    let Some(run) = runs.first() else {
        return Vec::new();
    };
    BASELINES
        .iter()
        .map(|(_, colour, value)| Line {
            colour: *colour,
            points: validation_points(run, "validation", *value),
            smooth: false,
            width: 2.0,
        })
        .collect()
}

type Label = (String, f32, f32, f32);

/// The share of a run's steps left out of a panel's value range.
const SETTLED: f32 = 0.02;

fn panel(
    pixmap: &mut Pixmap,
    (ox, oy): (u32, u32),
    title: &str,
    mut lines: Vec<Line>,
) -> Vec<Label> {
    let (ox, oy) = (ox as f32, oy as f32);
    let (x0, x1) = (ox + MARGIN_L, ox + PANEL_W as f32 - MARGIN_R);
    let (y0, y1) = (oy + MARGIN_T, oy + PANEL_H as f32 - MARGIN_B);
    for line in &mut lines {
        line.points.retain(|p| p.1.is_finite());
    }
    let all: Vec<&(f32, f32)> = lines.iter().flat_map(|l| &l.points).collect();
    let mut labels = vec![(title.to_string(), x0, oy + 6.0, 16.0)];
    stroke(
        pixmap,
        &[(x0, y0), (x0, y1), (x1, y1)],
        [120, 120, 120],
        1.0,
        255,
    );
    if all.is_empty() {
        labels.push((
            "not logged by this run".into(),
            x0 + 12.0,
            (y0 + y1) / 2.0,
            14.0,
        ));
        return labels;
    }
    let max_x = all.iter().map(|p| p.0).fold(1.0f32, f32::max);
    // The first 2% of steps (KL and the alignment NLL start in the thousands) would flatten
    // the rest; they are drawn clipped at the panel's edge.
    let settled: Vec<&(f32, f32)> = all
        .iter()
        .copied()
        .filter(|p| p.0 >= SETTLED * max_x)
        .collect();
    let ranged = if settled.is_empty() { &all } else { &settled };
    let (lo, hi) = ranged
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.1), hi.max(p.1))
        });
    let (lo, hi) = if hi - lo < 1e-6 {
        (lo - 0.5, hi + 0.5)
    } else {
        (lo, hi)
    };
    let to_px = |(x, y): (f32, f32)| {
        (
            x0 + (x1 - x0) * x / max_x,
            y1 - (y1 - y0) * (y.clamp(lo, hi) - lo) / (hi - lo),
        )
    };
    for line in &lines {
        let raw: Vec<(f32, f32)> = line.points.iter().map(|&p| to_px(p)).collect();
        if line.smooth {
            stroke(pixmap, &raw, line.colour, 1.0, 60);
            let smooth: Vec<(f32, f32)> = moving_average(&line.points)
                .into_iter()
                .map(to_px)
                .collect();
            stroke(pixmap, &smooth, line.colour, line.width, 255);
        } else {
            stroke(pixmap, &raw, line.colour, line.width, 255);
        }
    }
    for k in 0..=2 {
        let v = lo + (hi - lo) * k as f32 / 2.0;
        let label = format_value(v, (hi - lo) / 2.0);
        labels.push((label, ox + 4.0, to_px((0.0, v)).1 - 8.0, 13.0));
        let s = max_x * k as f32 / 2.0;
        labels.push((
            format!("{}", s.round() as u64),
            to_px((s, lo)).0 - 12.0,
            y1 + 8.0,
            13.0,
        ));
    }
    labels
}

/// A centred moving average over a window of 5% of the points.
fn moving_average(points: &[(f32, f32)]) -> Vec<(f32, f32)> {
    let half = (points.len() / 40).max(1);
    (0..points.len())
        .map(|i| {
            let window = &points[i.saturating_sub(half)..(i + half + 1).min(points.len())];
            (
                points[i].0,
                window.iter().map(|p| p.1).sum::<f32>() / window.len() as f32,
            )
        })
        .collect()
}

/// `v` with as many decimals as ticks `step` apart need to read differently.
fn format_value(v: f32, step: f32) -> String {
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10()).ceil().clamp(0.0, 5.0) as usize
    } else {
        0
    };
    let decimals = if v.abs() >= 100.0 {
        decimals
    } else {
        decimals.max(2)
    };
    format!("{v:.decimals$}")
}

pub(crate) fn stroke(
    pixmap: &mut Pixmap,
    points: &[(f32, f32)],
    colour: [u8; 3],
    width: f32,
    alpha: u8,
) {
    let mut path = PathBuilder::new();
    let Some(&(x, y)) = points.first() else {
        return;
    };
    path.move_to(x, y);
    for &(x, y) in &points[1..] {
        path.line_to(x, y);
    }
    let Some(path) = path.finish() else { return };
    let mut paint = Paint::default();
    paint.set_color_rgba8(colour[0], colour[1], colour[2], alpha);
    paint.anti_alias = true;
    let stroke = Stroke {
        width,
        ..Stroke::default()
    };
    pixmap.stroke_path(&path, &paint, &stroke, Transform::identity(), None);
}

pub(crate) fn to_rgb(pixmap: &Pixmap) -> RgbImage {
    let mut image = RgbImage::new(pixmap.width(), pixmap.height());
    for (pixel, src) in image.pixels_mut().zip(pixmap.pixels()) {
        let c = src.demultiply();
        pixel.0 = [c.red(), c.green(), c.blue()];
    }
    image
}
