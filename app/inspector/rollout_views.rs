//! What the rollout panel draws beside the frame: the action distribution over time as
//! heat maps and at the shown step as bars, the distance to the goal, z, and the caption.

use egui::{Color32, ColorImage, Sense, Vec2};
use egui_plot::{Line, Plot, Points, VLine};

use super::paint::ramp;
use crate::session::{Record, StepRecord};

/// Bins (rows, highest value on top) by steps (columns) of one axis's probabilities.
pub fn heat_image(record: &Record, axis: usize) -> ColorImage {
    let (steps, bins) = (record.steps.len().max(1), record.header.bins.count);
    let mut image = ColorImage::filled([steps, bins], ramp(0.0));
    for (t, step) in record.steps.iter().enumerate() {
        for (b, p) in step.probs[axis].iter().enumerate() {
            image[(t, bins - 1 - b)] = ramp(p.max(0.0).sqrt());
        }
    }
    image
}

pub fn caption(ui: &mut egui::Ui, record: &Record, t: usize) {
    let h = &record.header;
    ui.label(egui::RichText::new(record.instruction_at(t)).strong());
    ui.label(format!("task ({}): {}", h.family, h.task_sentence));
    let status = match t.checked_sub(1).map(|s| &record.steps[s]) {
        Some(s) => format!(
            "step {t}/{}  after action ({:+.3}, {:+.3}) m: {:.3} m to goal{}",
            record.steps.len(),
            s.action[0],
            s.action[1],
            s.distance,
            if s.success { "  solved" } else { "" }
        ),
        None => format!(
            "step 0/{}  {:.3} m to goal",
            record.steps.len(),
            record.distance(0)
        ),
    };
    ui.monospace(status);
    if record.done {
        let verdict = if record.success() {
            "solved"
        } else {
            "not solved"
        };
        ui.label(format!(
            "episode over: {verdict} after {} steps",
            record.steps.len()
        ));
    }
}

pub fn distance_plot(ui: &mut egui::Ui, record: &Record, t: usize) {
    let distances: Vec<[f64; 2]> = (0..record.frames.len())
        .map(|i| [i as f64, f64::from(record.distance(i))])
        .collect();
    let solved: Vec<[f64; 2]> = record
        .steps
        .iter()
        .enumerate()
        .filter(|(_, s)| s.success)
        .map(|(i, s)| [(i + 1) as f64, f64::from(s.distance)])
        .collect();
    let top = distances.iter().map(|d| d[1]).fold(0.0, f64::max) * 1.15;
    ui.label("distance to goal (m); green: solved");
    Plot::new("distance")
        .height(140.0)
        .width(ui.available_width().clamp(200.0, 640.0))
        .include_y(0.0)
        .include_y(top)
        .allow_scroll(false)
        .show(ui, |plot| {
            plot.line(Line::new("distance", distances).color(Color32::LIGHT_BLUE));
            plot.add(
                Points::new("solved", solved)
                    .color(Color32::GREEN)
                    .radius(3.0),
            );
            plot.add(VLine::new("now", t as f64).color(Color32::GRAY));
        });
}

/// pi(. | o<=t, z) at the shown step, both axes as bars over the bin centres; the bin
/// acted on is drawn solid.
pub fn current_distribution(ui: &mut egui::Ui, record: &Record, t: usize, step: &StepRecord) {
    let bins = record.header.bins;
    ui.label(format!(
        "π(a | o≤{t}, z) at observation {t}; the bin acted on is yellow"
    ));
    let width = ui.available_width().clamp(200.0, 640.0);
    ui.horizontal(|ui| {
        for (axis, name) in ["x", "y"].iter().enumerate() {
            let taken = bins.index(step.action[axis]);
            let bars = step.probs[axis]
                .iter()
                .enumerate()
                .map(|(b, p)| {
                    let bar = egui_plot::Bar::new(f64::from(bins.center(b)), f64::from(*p))
                        .width(f64::from(bins.range) * 2.0 / bins.count as f64 * 0.8);
                    if b == taken {
                        bar.fill(Color32::from_rgb(253, 231, 37))
                    } else {
                        bar
                    }
                })
                .collect();
            Plot::new(format!("pi {name}"))
                .width(width / 2.0 - 8.0)
                .height(120.0)
                .include_y(0.0)
                .include_y(1.0)
                .allow_scroll(false)
                .allow_drag(false)
                .allow_zoom(false)
                .x_axis_label(format!("a_{name} (m)"))
                .show(ui, |plot| {
                    plot.add(
                        egui_plot::BarChart::new(format!("a_{name}"), bars)
                            .color(Color32::from_rgb(33, 145, 140)),
                    );
                });
        }
    });
}

pub fn latent_strip(ui: &mut egui::Ui, mu: &[f32]) {
    ui.label(format!(
        "z acting at this step ({} numbers; colour: value in [-2, 2])",
        mu.len()
    ));
    let width = ui.available_width().clamp(200.0, 640.0);
    let (rect, _) = ui.allocate_exact_size(Vec2::new(width, 14.0), Sense::hover());
    let w = rect.width() / mu.len().max(1) as f32;
    for (i, v) in mu.iter().enumerate() {
        let x = rect.left() + i as f32 * w;
        let cell =
            egui::Rect::from_min_size(egui::pos2(x, rect.top()), Vec2::new(w, rect.height()));
        ui.painter().rect_filled(cell, 0.0, ramp((v + 2.0) / 4.0));
    }
}
