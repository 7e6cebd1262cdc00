//! The return panel's results: target against achieved return per game, read from an evaluation run of the panel or from `groot eval --json`.

use super::*;
use crate::inspector::paint::PALETTE;
use egui::{Color32, Key};
use egui_plot::{Line, MarkerShape, Plot, PlotPoints, Points};
use groot_core::env::atari::Game;
use groot_core::eval::returns::{ReturnColumn, ReturnInstruction};
use std::path::Path;

impl ReturnsPanel {
    pub(super) fn plot_view(&mut self, ui: &mut egui::Ui, side: f32) {
        ui.label(egui::RichText::new("Target against achieved").strong());
        ui.horizontal_wrapped(|ui| {
            let name = ui.label("rollouts").id;
            ui.add(egui::DragValue::new(&mut self.rollouts).range(1..=100))
                .labelled_by(name);
            let can = cfg!(feature = "atari") && self.eval_job.is_none();
            if ui
                .add_enabled(can, egui::Button::new("Evaluate this game"))
                .on_hover_text("targets -1, 0, 1 through e(z | r), and no instruction")
                .on_disabled_hover_text(disabled_reason())
                .clicked()
            {
                self.evaluate();
            }
        });
        ui.horizontal(|ui| {
            let name = ui.label("or plot").id;
            let field = ui
                .add(
                    egui::TextEdit::singleline(&mut self.results_path)
                        .desired_width(side - 90.0)
                        .hint_text("groot eval --json output"),
                )
                .labelled_by(name);
            let enter = field.lost_focus() && ui.input(|i| i.key_pressed(Key::Enter));
            if ui.button("Load").clicked() || enter {
                let path = std::path::PathBuf::from(&self.results_path);
                self.load_results(&path);
            }
        });
        if self.results.is_empty() {
            ui.weak("No evaluation yet.");
            return;
        }
        results_plot(ui, &self.results, side);
        for line in &self.results_lines {
            ui.monospace(line);
        }
    }
}

/// The columns of a `groot eval --json` file of an Atari run.
pub fn read_results(path: &Path) -> anyhow::Result<Vec<ReturnColumn>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow::anyhow!("{}: cannot read ({e})", path.display()))?;
    let columns: Vec<ReturnColumn> = serde_json::from_str(&text).map_err(|e| {
        anyhow::anyhow!(
            "{}: not the output of `groot eval --json` on an Atari run ({e})",
            path.display()
        )
    })?;
    anyhow::ensure!(!columns.is_empty(), "{}: no results", path.display());
    Ok(columns)
}

/// Target against achieved mean normalised return, per game and instruction, with the
/// diagonal and each game's no-instruction level as a dashed line.
pub(super) fn results_plot(ui: &mut egui::Ui, columns: &[ReturnColumn], side: f32) {
    let games: Vec<Game> = columns
        .iter()
        .flat_map(|c| c.games.iter().map(|g| g.game))
        .fold(Vec::new(), |mut v, g| {
            if !v.contains(&g) {
                v.push(g);
            }
            v
        });
    Plot::new("returns plot")
        .width(side)
        .height(side * 0.8)
        .x_axis_label("target r")
        .y_axis_label("achieved (normalised)")
        .legend(egui_plot::Legend::default())
        .show(ui, |plot| {
            plot.add(
                Line::new(
                    "target = achieved",
                    PlotPoints::from(vec![[-2.0, -2.0], [2.0, 2.0]]),
                )
                .color(Color32::from_gray(120)),
            );
            for c in columns {
                for g in &c.games {
                    let colour = PALETTE
                        [games.iter().position(|&x| x == g.game).unwrap_or(0) % PALETTE.len()];
                    let name = format!("{} · {}", g.game.name(), c.instruction.name());
                    if c.instruction == ReturnInstruction::None {
                        let level = g.targets.first().map_or(0.0, |t| t.achieved().0);
                        plot.add(
                            Line::new(name, PlotPoints::from(vec![[-2.0, level], [2.0, level]]))
                                .color(colour)
                                .style(egui_plot::LineStyle::dashed_dense()),
                        );
                        continue;
                    }
                    let at: Vec<[f64; 2]> = g
                        .targets
                        .iter()
                        .filter_map(|t| t.target.map(|r| [r, t.achieved().0]))
                        .collect();
                    plot.add(Line::new(name.clone(), PlotPoints::from(at.clone())).color(colour));
                    plot.add(Points::new(name, at).color(colour).radius(4.0));
                }
            }
        });
}

/// "breakout · return: -1: -1.07 ± 0.02 (412 steps), ... (Spearman +0.44, 95% +0.21 to
/// +0.62, 60 rollouts)", one line per game and instruction; the interval is the
/// bootstrap's.
pub fn spearman_lines(columns: &[ReturnColumn]) -> Vec<String> {
    let mut lines = Vec::new();
    for c in columns {
        for g in &c.games {
            let n: usize = g.targets.iter().map(|t| t.normalised.len()).sum();
            let rho = match (g.spearman, g.spearman_interval()) {
                (Some(r), Some([lo, hi])) => format!("{r:+.2}, 95% {lo:+.2} to {hi:+.2}"),
                (Some(r), None) => format!("{r:+.2}"),
                _ => "undefined".to_string(),
            };
            let mean = |t: &groot_core::eval::returns::TargetResult| match t.target {
                Some(r) => format!("{r:+}: {}", t.summary()),
                None => t.summary(),
            };
            let rows: Vec<String> = g.targets.iter().map(mean).collect();
            lines.push(format!(
                "{} · {}: {} (Spearman {rho}, {n} rollouts)",
                g.game.name(),
                c.instruction.name(),
                rows.join(", ")
            ));
        }
    }
    lines
}

/// A game's marker on the map, by its place in the run's games.
pub(super) fn game_shape(g: usize) -> MarkerShape {
    [
        MarkerShape::Circle,
        MarkerShape::Square,
        MarkerShape::Up,
        MarkerShape::Down,
        MarkerShape::Left,
        MarkerShape::Right,
    ][g % SHAPE_NAMES.len()]
}
