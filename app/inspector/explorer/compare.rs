//! Two runs' maps of the same episodes: the latents of the same videos and sentences under
//! another open checkpoint, mapped by t-SNE as the first, drawn beside it (or in its place,
//! toggled) and coloured the same way, each with its retrieval and alignment in a line.

use std::sync::Arc;

use super::Explorer;
use super::embed_job;
use crate::inspector::latent_map::Embedding;
use crate::inspector::{Checkpoint, Shared, run_picker};

/// How two maps share the panel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// Both, side by side.
    SideBySide,
    /// One at a time, the toggle picking which.
    Toggle,
}

/// Which map is drawn, in [`Layout::Toggle`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Which {
    /// The acting run's.
    A,
    /// The compared run's.
    B,
}

impl Explorer {
    /// Maps the same episodes under `other` too (None: one map), and starts over.
    pub fn compare_with(&mut self, other: Option<Arc<Checkpoint>>) {
        self.compare = other;
        self.compute();
    }

    /// The compared run's map, once computed.
    pub fn other_embedding(&self) -> Option<&Embedding> {
        self.other.as_deref()
    }

    /// Starts embedding the compared run's latents of the same `n` episodes.
    pub(super) fn compute_other(&mut self, n: usize) {
        self.other = None;
        if let Some(job) = &self.other_job {
            job.cancel();
        }
        self.other_job = None;
        let (Some(other), Some((_, _, data, _))) = (&self.compare, &self.source) else {
            return;
        };
        let job = (
            other.agent.clone(),
            other.held_out.clone(),
            data.clone(),
            other.config.train.segment,
        );
        self.other_job = Some(embed_job(
            "latents (B)",
            self.repaint.clone(),
            job,
            n,
            self.perplexity,
        ));
    }

    /// Takes the compared run's map when it is done.
    pub(super) fn poll_other(&mut self) {
        if let Some(job) = &mut self.other_job
            && let Some(result) = job.poll()
        {
            self.other_job = None;
            match result {
                Ok(e) => self.other = Some(Arc::new(e)),
                Err(e) => self.error = Some(format!("latents of the compared run: {e:#}")),
            }
        }
    }

    /// "compare with", the layout and the toggle.
    pub(super) fn compare_ui(&mut self, ui: &mut egui::Ui, shared: &Shared) {
        let others = shared.others(shared.checkpoint());
        if others.is_empty() {
            return;
        }
        ui.horizontal_wrapped(|ui| {
            let hover = "map the same episodes' latents under another open run";
            let current = self.compare.clone();
            if let Some(chosen) = run_picker(ui, "compare with", hover, &others, current.as_ref()) {
                self.compare_with(chosen);
            }
            if self.compare.is_some() {
                ui.selectable_value(&mut self.layout, Layout::SideBySide, "side by side");
                ui.selectable_value(&mut self.layout, Layout::Toggle, "toggle");
                if self.layout == Layout::Toggle {
                    let label = match self.which {
                        Which::A => "showing A: show B",
                        Which::B => "showing B: show A",
                    };
                    if ui.button(label).clicked() {
                        self.which = match self.which {
                            Which::A => Which::B,
                            Which::B => Which::A,
                        };
                    }
                }
            }
        });
    }

    /// Draws the two maps (or the toggled one), each under its run's name and over its
    /// retrieval and alignment line.
    pub(super) fn compared_maps(
        &mut self,
        ui: &mut egui::Ui,
        a: &Arc<Embedding>,
        a_name: &str,
        side: f32,
    ) {
        let b_name = self.compare.as_ref().map_or(String::new(), |c| c.name());
        let Some(b) = self.other.clone() else {
            ui.label(format!("A: {a_name}"));
            self.map(ui, a, side, Which::A);
            ui.horizontal(|ui| {
                ui.spinner();
                ui.label(format!("mapping the same episodes under B: {b_name}…"));
            });
            return;
        };
        let panel =
            |ui: &mut egui::Ui, me: &mut Self, e: &Arc<Embedding>, which, name: &str, side| {
                ui.vertical(|ui| {
                    ui.set_width(side);
                    let tag = if which == Which::A { "A" } else { "B" };
                    ui.label(egui::RichText::new(format!("{tag}: {name}")).strong());
                    me.map(ui, e, side, which);
                    ui.label(summary(e));
                });
            };
        match self.layout {
            Layout::SideBySide => {
                let half = (side / 2.0 - 8.0).max(160.0);
                ui.horizontal_top(|ui| {
                    panel(ui, self, a, Which::A, a_name, half);
                    panel(ui, self, &b, Which::B, &b_name, half);
                });
            }
            Layout::Toggle => match self.which {
                Which::A => panel(ui, self, a, Which::A, a_name, side),
                Which::B => panel(ui, self, &b, Which::B, &b_name, side),
            },
        }
    }
}

/// One run's map in numbers: how often a video's nearest sentence is of its own family
/// (against chance), and how much nearer its own sentence is than the others.
pub fn summary(e: &Embedding) -> String {
    let r = &e.retrieval;
    let a = &e.alignment;
    let mean = |v: &[f64]| {
        let kept: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        kept.iter().sum::<f64>() / kept.len().max(1) as f64
    };
    format!(
        "nearest sentence of the video's family {:.0}% (chance {:.0}%), own {:.0}%; distance to its own sentence {:.2} against {:.2} to the others",
        100.0 * r.family_top1,
        100.0 * r.family_chance,
        100.0 * r.own_top1,
        mean(&a.own_distance),
        mean(&a.other_distance)
    )
}
