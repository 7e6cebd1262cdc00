//! The second checkpoint of an A/B rollout: its own runner on the rollout panel's setup (the
//! same layout, instruction and reference), stepped as far as the panel's own, so that the
//! two frames, their captions and the step at which their actions part share one timeline.

use std::sync::Arc;

use egui::Vec2;
use groot_core::env::tabletop::render::Renderer;

use super::RolloutPanel;
use crate::clip;
use crate::inspector::paint::{CachedTexture, color_image};
use crate::inspector::rollout_views::caption;
use crate::inspector::runner::{Command, Event, Runner};
use crate::inspector::{Checkpoint, Shared, run_picker};
use crate::rrd;
use crate::session::{Record, Setup};

/// The other run's episode.
pub struct Counterpart {
    /// The run that acts in it.
    pub checkpoint: Arc<Checkpoint>,
    /// Its name (the run directory's).
    pub name: String,
    runner: Runner,
    record: Option<Record>,
    requested: usize,
    /// Why its episode could not start or go on.
    pub error: Option<String>,
    renderer: Option<Renderer>,
    picture: CachedTexture<(u64, usize, bool)>,
}

impl Counterpart {
    /// Starts `checkpoint`'s agent on `setup`.
    pub fn start(
        checkpoint: Arc<Checkpoint>,
        setup: Setup,
        repaint: Option<egui::Context>,
    ) -> Self {
        let runner = Runner::spawn(Some(checkpoint.agent.clone()), setup, repaint);
        Self {
            name: checkpoint.name(),
            checkpoint,
            runner,
            record: None,
            requested: 0,
            error: None,
            renderer: None,
            picture: CachedTexture::default(),
        }
    }

    /// Its rollout so far.
    pub fn record(&self) -> Option<&Record> {
        self.record.as_ref()
    }

    /// Asks for `steps` steps in all.
    pub fn request(&mut self, steps: usize) {
        if steps > self.requested {
            self.requested = steps;
            let _ = self.runner.target.send(Command::StepTo(steps));
        }
    }

    /// Whether it is still starting or stepping to where it was asked.
    pub fn busy(&self) -> bool {
        match &self.record {
            None => self.error.is_none(),
            Some(r) => !r.done && r.steps.len() < self.requested,
        }
    }

    /// Takes what its runner did.
    pub fn poll(&mut self) {
        for event in self.runner.events.try_iter() {
            match event {
                Event::Started(record) => self.record = Some(*record),
                Event::Step(frame, state, step, done) => {
                    if let Some(r) = &mut self.record {
                        r.push(frame, state, step, done);
                    }
                }
                Event::Failed(e) | Event::SteerFailed(e) => self.error = Some(e),
                Event::Steered(_) => {}
            }
        }
    }

    /// Its frame at observation `t` (held at its last once its episode is over), `side`
    /// pixels square, and its caption under its name.
    pub fn show(&mut self, ui: &mut egui::Ui, t: usize, goal: bool, generation: u64, side: f32) {
        ui.label(egui::RichText::new(format!("B: {}", self.name)).strong());
        let Some(record) = &self.record else {
            match &self.error {
                Some(e) => ui.colored_label(ui.visuals().warn_fg_color, e),
                None => ui.spinner(),
            };
            return;
        };
        let t = t.min(record.frames.len() - 1);
        let renderer = self.renderer.get_or_insert_with(|| {
            let blocks = record.header.tabletop.block_set.blocks();
            Renderer::new(blocks, side as u32, side as u32).expect("a valid size")
        });
        let texture = self
            .picture
            .get(ui.ctx(), "B frame", &(generation, t, goal), || {
                color_image(&record.picture(t, renderer, goal))
            });
        ui.image((texture.id(), Vec2::splat(side)));
        caption(ui, record, t);
    }
}

impl RolloutPanel {
    /// The "A/B with" choice among the other open tabletop runs; true when it changed.
    pub(super) fn compare_ui(&mut self, ui: &mut egui::Ui, shared: &Shared) -> bool {
        let others = shared.others(self.acting.as_ref());
        if others.is_empty() || self.oracle {
            return false;
        }
        let hover =
            "run another open checkpoint on the same episode and instruction, beside this one";
        match run_picker(ui, "A/B with", hover, &others, self.compare.as_ref()) {
            Some(chosen) => {
                self.compare = chosen;
                true
            }
            None => false,
        }
    }

    /// Where the two rollouts part, with a button to go there.
    pub(super) fn divergence_row(&mut self, ui: &mut egui::Ui) {
        let acting = self
            .acting
            .as_ref()
            .map_or("the agent".into(), |c| c.name());
        let other = self
            .counterpart
            .as_ref()
            .map_or(String::new(), |c| c.name.clone());
        ui.horizontal_wrapped(|ui| {
            ui.label(format!(
                "A/B: A is {acting}, B is {other}, on one episode and instruction."
            ));
            match self.divergence() {
                Some(t) => {
                    ui.label(
                        egui::RichText::new(format!(
                            "Their actions first differ by more than a bin at step {t}."
                        ))
                        .color(DIVERGENCE),
                    );
                    if ui.button(format!("go to step {t}")).clicked() {
                        self.playing = false;
                        self.seek(t);
                    }
                }
                None => {
                    ui.label("Their actions agree within a bin so far.");
                }
            }
            ui.label("(Steering acts on one run: choose A/B with nothing to steer.)");
        });
    }

    /// "Export to Rerun" and "Export GIF" of an A/B rollout: a tree per run, or the two
    /// side by side.
    pub(super) fn export_pair(
        &self,
        gif: bool,
        path: std::path::PathBuf,
    ) -> Option<crate::inspector::job::Job<std::path::PathBuf>> {
        let a = self.record.clone()?;
        let other = self.counterpart.as_ref()?;
        let b = other.record()?.clone();
        let names = [
            self.acting.as_ref().map_or("a".into(), |c| c.name()),
            other.name.clone(),
        ];
        let names = if names[0] == names[1] {
            ["a".into(), "b".into()]
        } else {
            names
        };
        let divergence = first_divergence_of(&a, &b);
        Some(crate::inspector::job::Job::spawn(
            "export",
            self.repaint.clone(),
            move |w| {
                w.stage("writing the A/B rollout", 0);
                if gif {
                    let frames =
                        clip::pair_frames([&a, &b], [&names[0], &names[1]], divergence, 2)?;
                    clip::write_gif(&frames, 10.0, &path)?;
                } else {
                    rrd::write_trees(&[(&names[0], &a), (&names[1], &b)], divergence, &path)?;
                }
                Ok(path)
            },
        ))
    }
}

fn first_divergence_of(a: &Record, b: &Record) -> Option<usize> {
    crate::compare::first_divergence(a, b)
}

/// The colour the step where A and B part is marked in.
pub const DIVERGENCE: egui::Color32 = egui::Color32::from_rgb(255, 150, 40);
