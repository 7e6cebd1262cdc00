//! The return panel's rollout: the game's frames as the agent saw them, stepped, with the action taken at each.

use super::*;
use crate::inspector::Stepper;
use egui::Vec2;
use groot_core::env::atari::OBSERVATION_SIDE;

impl ReturnsPanel {
    pub(super) fn rollout_view(&mut self, ui: &mut egui::Ui) {
        ui.label(egui::RichText::new("Rollout").strong());
        let Some(shown) = &self.shown else {
            ui.label(if cfg!(feature = "atari") {
                "Set a target and press New rollout: the agent plays one episode in ALE (sticky actions off), told e(z | r)."
            } else {
                disabled_reason()
            });
            return;
        };
        let len = shown.observations();
        ui.label(format!("{} · {}", shown.game.name(), shown.told));
        let t = self.cursor.min(len.saturating_sub(1));
        {
            let p = &shown.played;
            let so_far: f32 = p.rewards[..t].iter().sum();
            ui.label(format!(
                "return {:.0} (normalised {:+.2}) in {} steps · step {t}: {so_far:.0} so far{}",
                p.episode_return,
                shown.normalised,
                p.actions.len(),
                p.actions
                    .get(t)
                    .map_or(String::new(), |&a| format!(", then {}", action_name(a)))
            ));
            let key = (self.generation, t);
            let frame = &p.observations[t];
            let texture = self
                .picture
                .get(ui.ctx(), "atari frame", &key, || gray_image(frame));
            let drawn = ui.image((texture.id(), Vec2::splat(OBSERVATION_SIDE as f32 * ZOOM)));
            self.frame_rect = Some(drawn.rect);
        }
        ui.horizontal(|ui| {
            let play = if self.playing {
                "‖ pause"
            } else {
                "▶ play"
            };
            if ui.button(play).on_hover_text("space").clicked() {
                self.toggle_play();
            }
            let mut at = t;
            let slider = egui::Slider::new(&mut at, 0..=len.saturating_sub(1)).text("step");
            if ui.add(slider).changed() {
                self.playing = false;
                self.seek(at);
            }
        });
        ui.weak("space plays, ← → step");
    }
}

pub(super) fn gray_image(gray: &[u8]) -> egui::ColorImage {
    let side = OBSERVATION_SIDE as usize;
    let rgb: Vec<u8> = gray.iter().flat_map(|&v| [v, v, v]).collect();
    egui::ColorImage::from_rgb([side, side], &rgb)
}

/// An ALE action number by its name ("FIRE", "UPLEFT").
pub(super) fn action_name(action: i32) -> String {
    let name = usize::try_from(action)
        .ok()
        .and_then(|a| groot_core::env::atari::ACTION_NAMES.get(a));
    name.map_or(format!("action {action}"), |n| n.to_string())
}
