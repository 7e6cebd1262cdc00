//! Training curves from metrics.jsonl drawn to a PNG: BC per action, KL, R = BC/(BC+KL) and
//! the alignment NLL against the step, one colour per run, raw values faint under a moving
//! average.

use image::RgbImage;
use tiny_skia::{Color, Paint, PathBuilder, Pixmap, Stroke, Transform};

use crate::text;
use groot_core::train::StepMetrics;

const PANEL_W: u32 = 520;
const PANEL_H: u32 = 300;
const MARGIN_L: f32 = 64.0;
const MARGIN_R: f32 = 16.0;
const MARGIN_T: f32 = 34.0;
const MARGIN_B: f32 = 34.0;
const TITLE_H: u32 = 40;
/// Run colours, in order.
const COLOURS: [[u8; 3]; 6] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [148, 103, 189],
    [255, 127, 14],
    [23, 190, 207],
];

/// One quantity to plot.
struct Series {
    title: &'static str,
    value: fn(&StepMetrics) -> Option<f32>,
}

const SERIES: [Series; 4] = [
    Series {
        title: "BC per action (nats)",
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

/// Draws the curves of `runs` (name, metrics) into one image.
pub fn curves(runs: &[(String, Vec<StepMetrics>)]) -> RgbImage {
    let (w, h) = (2 * PANEL_W, 2 * PANEL_H + TITLE_H);
    let mut pixmap = Pixmap::new(w, h).expect("non-zero size");
    pixmap.fill(Color::WHITE);
    let mut labels = Vec::new();
    for (i, series) in SERIES.iter().enumerate() {
        let origin = ((i as u32 % 2) * PANEL_W, TITLE_H + (i as u32 / 2) * PANEL_H);
        labels.extend(panel(&mut pixmap, origin, series, runs));
    }
    let mut image = to_rgb(&pixmap);
    let mut x = 12.0;
    for (r, (name, metrics)) in runs.iter().enumerate() {
        let last = metrics
            .last()
            .map_or(String::new(), |m| format!(" ({} steps)", m.step + 1));
        let label = format!("{name}{last}");
        text::draw(
            &mut image,
            &label,
            x,
            10.0,
            18.0,
            COLOURS[r % COLOURS.len()],
        );
        x += 14.0 + 9.0 * label.len() as f32;
    }
    for (s, x, y, size) in labels {
        text::draw(&mut image, &s, x, y, size, [60, 60, 60]);
    }
    image
}

type Label = (String, f32, f32, f32);

fn panel(
    pixmap: &mut Pixmap,
    (ox, oy): (u32, u32),
    series: &Series,
    runs: &[(String, Vec<StepMetrics>)],
) -> Vec<Label> {
    let (ox, oy) = (ox as f32, oy as f32);
    let (x0, x1) = (ox + MARGIN_L, ox + PANEL_W as f32 - MARGIN_R);
    let (y0, y1) = (oy + MARGIN_T, oy + PANEL_H as f32 - MARGIN_B);
    let points: Vec<Vec<(f32, f32)>> = runs
        .iter()
        .map(|(_, m)| {
            m.iter()
                .filter_map(|m| {
                    (series.value)(m)
                        .filter(|v| v.is_finite())
                        .map(|v| (m.step as f32, v))
                })
                .collect()
        })
        .collect();
    let all: Vec<&(f32, f32)> = points.iter().flatten().collect();
    let mut labels = vec![(series.title.to_string(), x0, oy + 6.0, 16.0)];
    stroke(
        pixmap,
        &[(x0, y0), (x0, y1), (x1, y1)],
        [120, 120, 120],
        1.0,
        255,
    );
    if all.is_empty() {
        labels.push((
            "not logged by this objective".into(),
            x0 + 12.0,
            (y0 + y1) / 2.0,
            14.0,
        ));
        return labels;
    }
    let max_x = all.iter().map(|p| p.0).fold(1.0f32, f32::max);
    let (lo, hi) = all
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
            y1 - (y1 - y0) * (y - lo) / (hi - lo),
        )
    };
    for (r, pts) in points.iter().enumerate() {
        let colour = COLOURS[r % COLOURS.len()];
        let raw: Vec<(f32, f32)> = pts.iter().map(|&p| to_px(p)).collect();
        stroke(pixmap, &raw, colour, 1.0, 60);
        let smooth: Vec<(f32, f32)> = moving_average(pts).into_iter().map(to_px).collect();
        stroke(pixmap, &smooth, colour, 2.0, 255);
    }
    for k in 0..=2 {
        let v = lo + (hi - lo) * k as f32 / 2.0;
        labels.push((format_value(v), ox + 4.0, to_px((0.0, v)).1 - 8.0, 13.0));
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

fn format_value(v: f32) -> String {
    if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

fn stroke(pixmap: &mut Pixmap, points: &[(f32, f32)], colour: [u8; 3], width: f32, alpha: u8) {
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

fn to_rgb(pixmap: &Pixmap) -> RgbImage {
    let mut image = RgbImage::new(pixmap.width(), pixmap.height());
    for (pixel, src) in image.pixels_mut().zip(pixmap.pixels()) {
        let c = src.demultiply();
        pixel.0 = [c.red(), c.green(), c.blue()];
    }
    image
}
