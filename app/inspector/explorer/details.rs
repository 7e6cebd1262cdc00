//! The explorer's side column: the map's numbers, the selected episode, the probes, and whether videos land on their own sentences.

use super::*;
use crate::inspector::Action;
use crate::inspector::latent_map::{Embedding, NEIGHBOURS};
use crate::inspector::paint::ramp;
use crate::video::{Staging, Video};
use egui::Color32;
use groot_core::env::tabletop::tasks::Family;

impl Explorer {
    pub(super) fn details(&mut self, ui: &mut egui::Ui, e: &Embedding, actions: &mut Vec<Action>) {
        let videos = e.points.iter().filter(|p| p.video).count();
        ui.label(format!(
            "{} videos (●) and {} texts (◆); t-SNE perplexity {:.1}, {:.2} s",
            videos,
            e.points.len() - videos,
            e.perplexity,
            e.tsne_seconds
        ));
        ui.weak("Hover a marker to see its clip; click to select it.");
        ui.horizontal(|ui| {
            let name = ui.label("save as").id;
            ui.add(
                egui::TextEdit::singleline(&mut self.export_stem)
                    .desired_width(160.0)
                    .hint_text("path without extension"),
            )
            .labelled_by(name);
            let idle = self.export_job.is_none();
            if ui
                .add_enabled(idle, egui::Button::new("Save map (PNG + CSV)"))
                .on_hover_text(
                    "the map as coloured now to .png, every point's position and labels to .csv",
                )
                .clicked()
            {
                self.save_map();
            }
        });
        if let Some(written) = &self.exported {
            ui.weak(written);
        }
        ui.weak(format!("Pink stars (videos) and crosses (sentences) are yours, placed at the weighted mean position of their {NEIGHBOURS} nearest latents in z (t-SNE is not re-run)."));
        for p in &self.probes {
            ui.label(format!("• {}", p.name));
        }
        if let Some(p) = &self.steered {
            ui.label(
                egui::RichText::new(format!("□ {}", p.name)).color(Color32::from_rgb(255, 215, 0)),
            );
        }
        ui.separator();
        alignment_view(ui, e);
        ui.separator();
        let Some(i) = self.selected else {
            return;
        };
        let p = &e.points[i];
        ui.heading(format!("episode {}", p.episode));
        ui.label(&p.instruction);
        ui.label(format!(
            "{} · moves the {} · {} · {} · {}",
            p.family,
            p.block.full_name(),
            if p.labeled { "labeled" } else { "label hidden" },
            split_name(p.trained),
            if p.video {
                "video latent"
            } else {
                "text latent"
            }
        ));
        if ui.button("Play in the dataset browser").clicked() {
            actions.push(Action::ShowEpisode(p.episode));
        }
        if ui
            .button("Use the clip as the rollout's instruction")
            .clicked()
            && let Some(frames) = e.clips.get(&p.episode)
        {
            let staging = self.source.as_ref().and_then(|(_, _, data, _)| {
                let episode = data.episode(p.episode).ok()?;
                Staging::of_episode(&episode, 0..=frames.len() - 1).ok()
            });
            actions.push(Action::UseVideo(Video {
                name: format!("episode {} (first segment)", p.episode),
                frames: frames.clone(),
                staging,
            }));
        }
        if ui
            .button("Use the sentence as the rollout's instruction")
            .clicked()
        {
            actions.push(Action::UseText(p.instruction.clone()));
        }
    }
}

/// Whether video latents land among their own family's sentences: retrieval with chance
/// beside it, the confusion of video families by nearest-sentence family, and per family
/// the distance from a video to its own sentence against the other sentences.
pub(super) fn alignment_view(ui: &mut egui::Ui, e: &Embedding) {
    let r = &e.retrieval;
    ui.label(egui::RichText::new("Does a video land on its sentence?").strong());
    ui.label(format!(
        "nearest sentence of the video's family: {:.0}% (chance {:.0}%); its own sentence nearest {:.1}%, in the 5 nearest {:.1}% (chance {:.1}% / {:.1}%, {} sentences)",
        100.0 * r.family_top1,
        100.0 * r.family_chance,
        100.0 * r.own_top1,
        100.0 * r.own_top5,
        100.0 * r.own_chance.0,
        100.0 * r.own_chance.1,
        r.sentences
    ));
    let a = &e.alignment;
    egui::Grid::new("alignment")
        .striped(true)
        .spacing([6.0, 2.0])
        .show(ui, |ui| {
            ui.weak("video \\ nearest sentence");
            for f in Family::ALL {
                ui.weak(short(f));
            }
            ui.weak("own");
            ui.weak("others");
            ui.end_row();
            for (v, f) in Family::ALL.iter().enumerate() {
                ui.label(short(*f));
                let total = a.confusion[v].iter().sum::<usize>().max(1) as f32;
                for (s, &count) in a.confusion[v].iter().enumerate() {
                    let share = count as f32 / total;
                    let text = egui::RichText::new(format!("{count:>3}"))
                        .monospace()
                        .background_color(ramp(share).gamma_multiply(0.8))
                        .color(if v == s {
                            Color32::WHITE
                        } else {
                            Color32::LIGHT_GRAY
                        });
                    ui.label(text);
                }
                ui.monospace(format!("{:.2}", a.own_distance[v]));
                ui.monospace(format!("{:.2}", a.other_distance[v]));
                ui.end_row();
            }
        });
    ui.weak("rows: videos by family; columns: the family of their nearest sentence in z; own / others: mean distance to the video's own sentence and to the other sentences");
}

/// A family's name in a few letters, for table headings.
pub(super) fn short(f: Family) -> &'static str {
    match f {
        Family::BlockToBlock => "b2b",
        Family::BlockToAbsoluteLocation => "abs",
        Family::BlockToRelativeLocation => "rel",
        Family::BlockToBlockRelativeLocation => "b2b-rel",
        Family::Separate => "sep",
    }
}
