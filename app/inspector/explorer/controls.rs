//! The explorer's controls: how many episodes, perplexity, colouring, the sentence to embed, and saving the map.

use super::*;
use crate::inspector::Shared;
use crate::inspector::job::Job;
use crate::inspector::latent_map::{write_csv, write_png};

impl Explorer {
    pub(super) fn controls(&mut self, ui: &mut egui::Ui, shared: &Shared) {
        let limit = shared.data.as_ref().map_or(1, |d| d.len());
        ui.horizontal_wrapped(|ui| {
            let name = ui.label("episodes").id;
            ui.add(egui::DragValue::new(&mut self.episodes).range(4..=limit.max(4)))
                .labelled_by(name);
            if ui
                .button("Embed")
                .on_hover_text("embed the episodes' videos and instructions, then t-SNE")
                .clicked()
            {
                self.compute();
            }
            ui.separator();
            let n = self
                .embedding
                .as_ref()
                .map_or(2 * self.episodes.min(limit), |e| e.points.len());
            let top = ((n.saturating_sub(1)) as f32 / 3.0 - 0.01).max(2.0);
            ui.add(
                egui::Slider::new(&mut self.perplexity, 2.0..=top.min(100.0))
                    .max_decimals(1)
                    .text("perplexity"),
            );
            let ready = self.embedding.is_some() && self.rerun.is_none();
            if ui
                .add_enabled(ready, egui::Button::new("Run t-SNE"))
                .clicked()
            {
                self.rerun_tsne();
            }
            ui.separator();
            ui.label("colour by");
            ui.selectable_value(&mut self.colouring, Colouring::Family, "family");
            ui.selectable_value(&mut self.colouring, Colouring::Block, "block");
            ui.selectable_value(&mut self.colouring, Colouring::Label, "label");
            ui.selectable_value(&mut self.colouring, Colouring::Split, "held out")
                .on_hover_text("whether the checkpoint trained on the episode (known for its own dataset and slices of it)");
            ui.checkbox(&mut self.join, "join video ↔ own text");
        });
        ui.horizontal(|ui| {
            ui.label("sentence:");
            let field = ui.add(
                egui::TextEdit::singleline(&mut self.sentence)
                    .desired_width(320.0)
                    .hint_text("a sentence to embed"),
            );
            let enter = field.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
            if ui.button("Embed sentence").clicked() || enter {
                self.embed_sentence(shared);
            }
            ui.weak("(drop a GIF or PNG folder on the window to embed a video)");
        });
        self.compare_ui(ui, shared);
    }
    /// Writes the map as it is coloured now to `<stem>.png` and its points to `<stem>.csv`,
    /// on a worker.
    pub fn save_map(&mut self) {
        let Some(e) = self.embedding.clone() else {
            self.error = Some("save map: there is no map yet".into());
            return;
        };
        let colours: Vec<[u8; 3]> = e
            .points
            .iter()
            .map(|p| {
                let c = self.colour(p);
                [c.r(), c.g(), c.b()]
            })
            .collect();
        let stem = std::path::PathBuf::from(&self.export_stem);
        self.exported = None;
        self.export_job = Some(Job::spawn("save map", self.repaint.clone(), move |w| {
            w.stage("writing", 0);
            let (png, csv) = (stem.with_extension("png"), stem.with_extension("csv"));
            write_png(&e, &colours, &png)?;
            write_csv(&e, &csv)?;
            Ok(format!("wrote {} and {}", png.display(), csv.display()))
        }));
    }
}
