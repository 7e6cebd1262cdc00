//! The rollout panel's ways out: streaming every step to a running Rerun viewer, and
//! exporting the episode (or an A/B pair) as a Rerun recording or a GIF.

use std::path::PathBuf;

use super::RolloutPanel;
use crate::inspector::job::{Job, progress_ui};
use crate::inspector::runner::Event;
use crate::stream::{Stream, Update};
use crate::{clip, rrd};

impl RolloutPanel {
    /// Starts streaming to the viewer at `stream_addr` (on a worker: connecting may take
    /// a moment), or stops.
    pub fn set_streaming(&mut self, on: bool) {
        if !on {
            self.stream = None;
            self.connecting = None;
            return;
        }
        if self.stream.is_some() || self.connecting.is_some() {
            return;
        }
        let addr = self.stream_addr.clone();
        self.connecting = Some(Job::spawn(
            "connect to Rerun",
            self.repaint.clone(),
            move |w| {
                w.stage(&format!("connecting to {addr}"), 0);
                Stream::connect(&addr)
            },
        ));
    }

    /// Whether every step goes to a Rerun viewer as it is computed.
    pub fn streaming(&self) -> bool {
        self.stream.is_some()
    }

    /// Passes what the runner did on to the viewer being streamed to.
    pub(super) fn forward(&self, event: &Event) {
        let Some(stream) = &self.stream else { return };
        match event {
            Event::Started(record) => stream.send(Update::Record(record.clone())),
            Event::Step(frame, state, step, done) => stream.send(Update::Step(
                frame.clone(),
                state.clone(),
                step.clone(),
                *done,
            )),
            Event::Steered(steer) => stream.send(Update::Steered(steer.clone())),
            Event::Failed(_) | Event::SteerFailed(_) => {}
        }
    }

    pub(super) fn export_ui(&mut self, ui: &mut egui::Ui) {
        if let Some(job) = &self.connecting
            && progress_ui(ui, job)
        {
            self.connecting = None;
        }
        let mut on = self.stream.is_some() || self.connecting.is_some();
        if ui
            .checkbox(&mut on, "Stream to Rerun")
            .on_hover_text("send every step, as it is computed, to a running Rerun viewer (`rerun`) at this address")
            .changed()
        {
            self.set_streaming(on);
        }
        let at = ui.label("at").id;
        ui.add_enabled(
            self.stream.is_none(),
            egui::TextEdit::singleline(&mut self.stream_addr)
                .desired_width(120.0)
                .hint_text("host:port of a `rerun` viewer"),
        )
        .labelled_by(at);
        if let Some(job) = &self.export {
            if progress_ui(ui, job) {
                self.export = None;
            }
            return;
        }
        let Some(record) = &self.record else { return };
        if self.export_path.is_empty() {
            self.export_path = format!(
                "rollout-{}-seed{}.rrd",
                record.header.family, record.header.seed
            );
        }
        ui.add(
            egui::TextEdit::singleline(&mut self.export_path)
                .desired_width(200.0)
                .hint_text("file.rrd"),
        );
        let rerun = ui.button("Export to Rerun").clicked();
        let gif = ui
            .button("Export GIF")
            .on_hover_text("every step at 10 frames/s, the frame with its caption (the file name's extension becomes .gif)")
            .clicked();
        if rerun || gif {
            let record = record.clone();
            let extension = if gif { "gif" } else { "rrd" };
            let path = PathBuf::from(&self.export_path).with_extension(extension);
            self.export_path = path.display().to_string();
            if self.counterpart.is_some() {
                self.export = self.export_pair(gif, path);
                return;
            }
            self.export = Some(Job::spawn("export", self.repaint.clone(), move |w| {
                w.stage(&format!("writing .{extension}"), 0);
                if gif {
                    clip::write_gif(&clip::rollout_frames(&record, 2)?, 10.0, &path)?;
                } else {
                    rrd::write(&record, &path)?;
                }
                Ok(path)
            }));
        }
    }
}
