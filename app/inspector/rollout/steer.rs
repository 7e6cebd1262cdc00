//! Steering: from the step shown, the episode acts on its latent blended with another
//! instruction's.

use super::{RolloutPanel, Source};
use crate::inspector::runner::Command;
use crate::session::{Blend, Steer};

impl RolloutPanel {
    /// From the observation shown on, acts on the episode's latent blended `alpha` of the
    /// way towards `steer_towards` (its mean, or with `sample` a draw from the mixture);
    /// the steps after it are dropped and recomputed.
    pub fn steer(&mut self, sample: bool) {
        let towards = match self.instruction(self.steer_towards, &self.steer_text) {
            Ok(i) => i,
            Err(e) => {
                self.error = Some(e);
                return;
            }
        };
        let Some(runner) = &self.runner else { return };
        self.samples += u64::from(sample);
        let blend = Blend {
            towards,
            alpha: self.alpha,
            sample: sample.then(|| groot_core::seed::derive(self.seed, 0x57ee, self.samples)),
        };
        self.steering = runner
            .target
            .send(Command::Steer(self.shown(), blend))
            .is_ok();
        self.error = None;
    }

    pub(super) fn steer_row(&mut self, ui: &mut egui::Ui) {
        let mut apply = false;
        let mut sample = false;
        ui.horizontal_wrapped(|ui| {
            let name = ui.label("Steer: blend with").id;
            egui::ComboBox::from_id_salt("steer towards")
                .selected_text(self.steer_towards.title())
                .show_ui(ui, |ui| {
                    for s in Source::ALL {
                        ui.selectable_value(&mut self.steer_towards, s, s.title());
                    }
                })
                .response
                .labelled_by(name);
            if self.steer_towards == Source::Typed {
                ui.add(
                    egui::TextEdit::singleline(&mut self.steer_text)
                        .desired_width(220.0)
                        .hint_text("the other sentence"),
                );
            }
            let slider = ui
                .add(egui::Slider::new(&mut self.alpha, 0.0..=1.0).text("of the way"))
                .on_hover_text("0: the episode's instruction; 1: the other alone. Releasing the slider steers from this step.");
            apply |= slider.drag_stopped();
            apply |= ui
                .button(format!("Steer from step {}", self.shown()))
                .on_hover_text("go back to this step and act on the blend of the two means from here")
                .clicked();
            sample |= ui
                .button("Sample z")
                .on_hover_text("act on a draw from the mixture of the two instructions' Gaussians instead of the mean")
                .clicked();
        });
        if apply || sample {
            self.steer(sample);
        }
    }

    /// The latest steer, once: for the explorer to mark where z went.
    pub fn take_steered(&mut self) -> Option<Steer> {
        self.steered.take()
    }
}
