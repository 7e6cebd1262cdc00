//! The rollout panel's transport: play, pause, step, scrub, with the keys of a stepper.

use super::RolloutPanel;
use crate::inspector::Stepper;

impl Stepper for RolloutPanel {
    fn toggle_play(&mut self) {
        self.playing = !self.playing;
        if self.playing {
            let at_end = self
                .record
                .as_ref()
                .is_some_and(|r| r.done && self.shown() + 1 >= r.frames.len());
            if at_end {
                self.cursor = 0;
            }
            self.seek(self.cursor);
        }
    }

    fn step_by_one(&mut self, forward: bool) {
        self.playing = false;
        match forward {
            true => self.seek(self.cursor + 1),
            false => self.seek(self.shown().saturating_sub(1)),
        }
    }
}

impl RolloutPanel {
    pub(super) fn play(&mut self, ui: &egui::Ui) {
        if !self.playing {
            return;
        }
        let now = ui.input(|i| i.time);
        let period = 1.0 / f64::from(self.speed.max(0.1));
        if now - self.last_advance >= period {
            let Some(r) = &self.record else { return };
            let (len, done) = (r.frames.len(), r.done);
            if self.cursor + 1 < len {
                self.last_advance = now;
                self.seek(self.cursor + 1);
            } else if self.cursor + 1 > len {
                // Still catching up with an earlier seek.
            } else if done {
                self.playing = false;
            } else {
                self.seek(self.cursor);
            }
        }
        // Wake for the next step, not every frame: on a software renderer each frame costs.
        let wait = (self.last_advance + period - now).clamp(0.0, period);
        ui.ctx()
            .request_repaint_after(std::time::Duration::from_secs_f64(wait));
    }

    pub(super) fn transport_row(&mut self, ui: &mut egui::Ui) {
        let (len, done) = self
            .record
            .as_ref()
            .map_or((1, false), |r| (r.frames.len(), r.done));
        ui.horizontal_wrapped(|ui| {
            if ui.button("|◀").on_hover_text("first step").clicked() {
                self.playing = false;
                self.seek(0);
            }
            if ui.button("◀").on_hover_text("step back (←)").clicked() {
                self.playing = false;
                self.seek(self.shown().saturating_sub(1));
            }
            let play = if self.playing {
                "‖ pause"
            } else {
                "▶ play"
            };
            if ui.button(play).on_hover_text("space").clicked() {
                self.toggle_play();
            }
            if ui.button("▶|").on_hover_text("step (→)").clicked() {
                self.playing = false;
                self.seek(self.cursor + 1);
            }
            ui.add(
                egui::Slider::new(&mut self.speed, 1.0..=60.0)
                    .text("steps/s")
                    .logarithmic(true),
            );
            let mut t = self.shown();
            let slider = egui::Slider::new(&mut t, 0..=len - 1).text(if done {
                "step (done)"
            } else {
                "step"
            });
            if ui.add(slider).changed() {
                self.playing = false;
                self.seek(t);
            }
            ui.checkbox(&mut self.goal, "goal region");
            ui.separator();
            self.export_ui(ui);
        });
    }
}
