//! The rollout panel: choose an instruction, a family and a seed; step, play and scrub the
//! policy's episode; see the frame (with the goal region), the action distribution over
//! time as a heat map, and the distance to the goal; export the episode to Rerun.
//!
//! The episode runs on its own thread ([`Runner`]), which steps only as far as the panel
//! asks, so stepping and playing never block the window. An A/B rollout runs a second open
//! checkpoint on the same episode beside it ([`Counterpart`]), on the same timeline, with
//! the step at which their actions first differ by more than a bin marked.

use std::path::PathBuf;
use std::sync::Arc;

use egui::{Color32, Key, Sense, Stroke, Vec2};
use groot_core::env::tabletop::render::Renderer;
use groot_core::env::tabletop::tasks::Family;
use groot_core::model::Agent;

use super::Panel;
use super::job::Job;
use super::paint::{CachedTexture, color_image, ramp};
use super::rollout_views::{
    caption, current_distribution, distance_plot, heat_image, latent_strip,
};
use super::runner::{Command, Event, Runner};
use super::{Action, Checkpoint, Shared};
use crate::compare::first_divergence;
use crate::session::{Instruction, Record, Setup, Steer};
use crate::stream::{DEFAULT_ADDR, Stream, Update};
use crate::video::Video;
use compare::Counterpart;

mod compare;
mod export;
mod steer;
mod transport;

/// Side of the large frame, pixels.
const PICTURE: u32 = 512;
/// Side of the reference video's frame beside it, pixels.
const REFERENCE: u32 = 256;
/// Steps the runner computes ahead of the cursor while playing.
const LOOKAHEAD: usize = 8;

/// Where the agent's instruction comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// The episode's generated sentence.
    TaskSentence,
    /// The sentence in the text field.
    Typed,
    /// The video picked in the explorer or browser, or dropped on the window.
    Video,
    /// An oracle demonstration of the task from another layout.
    Demonstration,
}

impl Source {
    const ALL: [Source; 4] = [
        Source::TaskSentence,
        Source::Typed,
        Source::Video,
        Source::Demonstration,
    ];

    fn title(self) -> &'static str {
        match self {
            Source::TaskSentence => "the task's sentence",
            Source::Typed => "typed text",
            Source::Video => "a reference video",
            Source::Demonstration => "an oracle demonstration",
        }
    }
}

/// The rollout panel's state.
pub struct RolloutPanel {
    /// Seeds the layout and the task.
    pub seed: u64,
    /// The task family.
    pub family: Family,
    /// Where the instruction comes from.
    pub source: Source,
    /// The typed sentence.
    pub typed: String,
    /// The reference video, once one is picked or dropped.
    pub video: Option<Video>,
    /// Act with the scripted oracle.
    pub oracle: bool,
    /// Draw the goal region on the frame.
    pub goal: bool,
    /// Playing (advancing the cursor by itself).
    pub playing: bool,
    /// Steps per second while playing.
    pub speed: f32,
    /// The observation shown.
    pub cursor: usize,
    /// What a steer blends the episode's instruction with.
    pub steer_towards: Source,
    /// The sentence a steer blends towards, when `steer_towards` is typed text.
    pub steer_text: String,
    /// How far a steer goes: 0 the episode's instruction, 1 the other alone.
    pub alpha: f32,
    samples: u64,
    /// A steer was sent and has not come back.
    steering: bool,
    /// The latest steer, until the explorer has marked it.
    steered: Option<Steer>,
    record: Option<Record>,
    runner: Option<Runner>,
    requested: usize,
    error: Option<String>,
    last_advance: f64,
    generation: u64,
    renderer: Option<Renderer>,
    picture: CachedTexture<(u64, usize, bool)>,
    reference_renderer: Option<Renderer>,
    reference_picture: CachedTexture<(u64, usize)>,
    heat: [CachedTexture<(u64, usize)>; 2],
    /// Where "Export to Rerun" writes (empty: a name from the family and seed).
    pub export_path: String,
    export: Option<Job<PathBuf>>,
    /// Where "Stream to Rerun" connects (a running `rerun` viewer).
    pub stream_addr: String,
    /// The viewer every step is streamed to, while streaming.
    stream: Option<Stream>,
    connecting: Option<Job<Stream>>,
    repaint: Option<egui::Context>,
    agent: Option<Agent>,
    acting: Option<Arc<Checkpoint>>,
    /// The run an A/B rollout sets beside the acting one.
    pub compare: Option<Arc<Checkpoint>>,
    counterpart: Option<Counterpart>,
}

impl Default for RolloutPanel {
    fn default() -> Self {
        Self {
            seed: 0,
            family: Family::BlockToBlock,
            source: Source::TaskSentence,
            typed: "push the red moon to the blue cube".into(),
            video: None,
            oracle: false,
            goal: true,
            playing: false,
            speed: 10.0,
            cursor: 0,
            steer_towards: Source::Typed,
            steer_text: "push the blue cube to the top left corner".into(),
            alpha: 0.5,
            samples: 0,
            steering: false,
            steered: None,
            record: None,
            runner: None,
            requested: 0,
            error: None,
            last_advance: 0.0,
            generation: 0,
            renderer: None,
            picture: CachedTexture::default(),
            reference_renderer: None,
            reference_picture: CachedTexture::default(),
            heat: Default::default(),
            export_path: String::new(),
            export: None,
            stream_addr: DEFAULT_ADDR.into(),
            stream: None,
            connecting: None,
            repaint: None,
            agent: None,
            acting: None,
            compare: None,
            counterpart: None,
        }
    }
}

impl RolloutPanel {
    /// The A/B rollout's other episode, while one runs.
    pub fn counterpart(&self) -> Option<&Counterpart> {
        self.counterpart.as_ref()
    }

    /// The step at which the two rollouts' actions first differ by more than a bin, as far
    /// as both have gone.
    pub fn divergence(&self) -> Option<usize> {
        let (a, b) = (self.record.as_ref()?, self.counterpart.as_ref()?.record()?);
        first_divergence(a, b)
    }

    /// Sets `other` beside the acting run (None: one rollout) and starts over.
    pub fn compare_with(&mut self, other: Option<Arc<Checkpoint>>) {
        self.compare = other;
        self.reset();
    }

    /// The rollout so far.
    pub fn record(&self) -> Option<&Record> {
        self.record.as_ref()
    }

    /// The checkpoint changed: start over with it (the oracle when there is none).
    pub fn refresh(&mut self, shared: &Shared, repaint: Option<egui::Context>) {
        self.repaint = repaint;
        let same = match (&self.acting, shared.checkpoint()) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (a, b) => a.is_none() && b.is_none(),
        };
        if same && self.runner.is_some() {
            // Only the dataset changed: the episode does not depend on it.
            return;
        }
        self.acting = shared.checkpoint().cloned();
        if let (Some(a), Some(b)) = (&self.acting, &self.compare)
            && Arc::ptr_eq(a, b)
        {
            self.compare = None;
        }
        let had_agent = self.agent.is_some();
        self.agent = shared.checkpoint().map(|c| c.agent.clone());
        match (had_agent, self.agent.is_some()) {
            (_, false) => self.oracle = true,
            (false, true) => self.oracle = false,
            (true, true) => {}
        }
        self.reset();
    }

    /// Makes `video` the instruction and starts over.
    pub fn use_video(&mut self, video: Video) {
        self.video = Some(video);
        self.source = Source::Video;
        if self.agent.is_some() {
            self.oracle = false;
        }
        self.reset();
    }

    /// Makes `text` the instruction and starts over.
    pub fn use_text(&mut self, text: String) {
        self.typed = text;
        self.source = Source::Typed;
        if self.agent.is_some() {
            self.oracle = false;
        }
        self.reset();
    }

    /// Starts the episode of the current settings from its first observation.
    pub fn reset(&mut self) {
        let instruction = match self.instruction(self.source, &self.typed) {
            Ok(i) => i,
            Err(e) => {
                self.error = Some(e);
                return;
            }
        };
        let setup = Setup {
            seed: self.seed,
            family: self.family,
            instruction,
            oracle: self.oracle,
        };
        self.counterpart = match (&self.compare, self.oracle) {
            (Some(other), false) => Some(Counterpart::start(
                other.clone(),
                setup.clone(),
                self.repaint.clone(),
            )),
            _ => None,
        };
        self.runner = Some(Runner::spawn(
            self.agent.clone(),
            setup,
            self.repaint.clone(),
        ));
        self.record = None;
        self.error = None;
        self.cursor = 0;
        self.requested = 0;
        self.playing = false;
        self.generation += 1;
    }

    /// The instruction `source` names now (`typed` for typed text).
    fn instruction(&self, source: Source, typed: &str) -> Result<Instruction, String> {
        Ok(match source {
            Source::TaskSentence => Instruction::TaskSentence,
            Source::Typed => Instruction::Text(typed.to_string()),
            Source::Video => match &self.video {
                Some(v) => Instruction::Video(v.clone()),
                None => return Err("no reference video yet: pick one in the explorer or the dataset browser, or drop a GIF on the window".into()),
            },
            Source::Demonstration => Instruction::Demonstration,
        })
    }

    /// Moves the cursor to observation `t`, asking the runner for the steps it needs; the
    /// frame shown catches up as they arrive.
    pub fn seek(&mut self, t: usize) {
        self.cursor = t;
        self.request(t + if self.playing { LOOKAHEAD } else { 0 });
        self.clamp_cursor();
    }

    /// The observation shown: the cursor, or the latest one while the runner catches up.
    fn shown(&self) -> usize {
        let last = self.record.as_ref().map_or(0, |r| r.frames.len() - 1);
        self.cursor.min(last)
    }

    fn request(&mut self, steps: usize) {
        if let Some(other) = &mut self.counterpart {
            other.request(steps);
        }
        if steps > self.requested
            && let Some(runner) = &self.runner
        {
            self.requested = steps;
            let _ = runner.target.send(Command::StepTo(steps));
        }
    }

    /// Past the end of a finished episode there is nothing to wait for.
    fn clamp_cursor(&mut self) {
        if let Some(r) = &self.record
            && r.done
        {
            self.cursor = self.cursor.min(r.frames.len() - 1);
        }
    }

    /// Draws the panel.
    pub fn show(&mut self, ui: &mut egui::Ui, shared: &Shared, _actions: &mut Vec<Action>) {
        if self.runner.is_none() && self.error.is_none() {
            self.refresh(shared, Some(ui.ctx().clone()));
        }
        self.poll();
        super::stepper_keyboard(ui, self);
        self.play(ui);
        self.setup_row(ui, shared);
        self.transport_row(ui);
        if self.counterpart.is_some() {
            self.divergence_row(ui);
        } else if !self.oracle && self.record.is_some() {
            self.steer_row(ui);
        }
        if let Some(e) = &self.error {
            ui.colored_label(ui.visuals().warn_fg_color, e);
        }
        ui.separator();
        if self.record.is_none() {
            if self.error.is_none() {
                ui.horizontal(|ui| {
                    ui.spinner();
                    ui.label("starting the episode (encoding the instruction)…");
                    if ui.button("Cancel").clicked() {
                        // The runner's thread ends when it finds nobody listening.
                        self.runner = None;
                        self.error = Some("cancelled: press Reset to start again".into());
                    }
                });
            }
            return;
        }
        self.body(ui);
    }

    fn setup_row(&mut self, ui: &mut egui::Ui, shared: &Shared) {
        let mut reset = false;
        ui.horizontal_wrapped(|ui| {
            ui.label("Policy:");
            let has_agent = shared.checkpoint().is_some();
            ui.add_enabled_ui(has_agent, |ui| {
                reset |= ui.radio_value(&mut self.oracle, false, "agent").changed();
            });
            reset |= ui.radio_value(&mut self.oracle, true, "oracle").changed();
            ui.separator();
            ui.add_enabled_ui(!self.oracle, |ui| {
                let name = ui.label("Instruction:").id;
                egui::ComboBox::from_id_salt("instruction source")
                    .selected_text(self.source.title())
                    .show_ui(ui, |ui| {
                        for s in Source::ALL {
                            reset |= ui
                                .selectable_value(&mut self.source, s, s.title())
                                .changed();
                        }
                    })
                    .response
                    .labelled_by(name);
                match self.source {
                    Source::Typed => {
                        let field = ui.add(
                            egui::TextEdit::singleline(&mut self.typed)
                                .desired_width(260.0)
                                .hint_text("a sentence for the agent"),
                        );
                        reset |= field.lost_focus() && ui.input(|i| i.key_pressed(Key::Enter));
                    }
                    Source::Video => {
                        ui.label(match &self.video {
                            Some(v) => format!("{} ({} frames)", v.name, v.frames.len()),
                            None => "none yet: pick one in the explorer or browser, or drop a GIF"
                                .into(),
                        });
                    }
                    _ => {}
                }
            });
            ui.separator();
            let name = ui.label("task").id;
            egui::ComboBox::from_id_salt("rollout family")
                .selected_text(self.family.name())
                .show_ui(ui, |ui| {
                    for f in Family::ALL {
                        reset |= ui.selectable_value(&mut self.family, f, f.name()).changed();
                    }
                })
                .response
                .labelled_by(name);
            let name = ui.label("seed").id;
            reset |= ui
                .add(egui::DragValue::new(&mut self.seed))
                .labelled_by(name)
                .changed();
            reset |= ui.button("Reset").clicked();
            reset |= self.compare_ui(ui, shared);
        });
        if reset {
            self.reset();
        }
    }

    fn body(&mut self, ui: &mut egui::Ui) {
        self.clamp_cursor();
        ui.horizontal_top(|ui| {
            ui.vertical(|ui| self.picture(ui));
            let (t, goal, generation) = (self.shown(), self.goal, self.generation);
            if let Some(other) = &mut self.counterpart {
                let side = (ui.available_height() - 90.0).clamp(200.0, PICTURE as f32);
                ui.vertical(|ui| other.show(ui, t, goal, generation, side));
            }
            if self
                .record
                .as_ref()
                .is_some_and(|r| r.header.reference.is_some())
            {
                ui.vertical(|ui| self.reference(ui));
            }
            ui.vertical(|ui| {
                for axis in 0..2 {
                    self.heat_map(ui, axis);
                }
                let record = self.record.as_ref().expect("checked by show");
                distance_plot(ui, record, self.shown());
                // The z acting at the shown step: a steer's, or the instruction's mean.
                let steered = record.steer_at(self.shown()).map(|s| &s.z);
                if let Some(z) = steered.or(record.header.z.as_ref().map(|(mu, _)| mu)) {
                    latent_strip(ui, z);
                }
                let t = self.shown().min(record.steps.len().saturating_sub(1));
                if let Some(step) = record.steps.get(t) {
                    current_distribution(ui, record, t, step);
                }
            });
        });
    }

    fn picture(&mut self, ui: &mut egui::Ui) {
        let record = self.record.as_ref().expect("checked by show");
        let (t, goal) = (self.shown(), self.goal);
        let renderer = self.renderer.get_or_insert_with(|| {
            let blocks = record.header.tabletop.block_set.blocks();
            Renderer::new(blocks, PICTURE, PICTURE).expect("a valid size")
        });
        let key = (self.generation, t, goal);
        let texture = self.picture.get(ui.ctx(), "rollout frame", &key, || {
            color_image(&record.picture(t, renderer, goal))
        });
        if self.counterpart.is_some() {
            let name = self
                .acting
                .as_ref()
                .map_or("the agent".into(), |c| c.name());
            ui.label(egui::RichText::new(format!("A: {name}")).strong());
        }
        let room = if self.counterpart.is_some() {
            90.0
        } else {
            70.0
        };
        let side = (ui.available_height() - room).clamp(200.0, PICTURE as f32);
        ui.image((texture.id(), Vec2::splat(side)));
        caption(ui, record, t);
    }

    /// The reference video beside the rollout, at the same step (held at its last frame),
    /// with its own task's goal region when it is an oracle demonstration.
    fn reference(&mut self, ui: &mut egui::Ui) {
        let record = self.record.as_ref().expect("checked by show");
        let reference = record.header.reference.as_ref().expect("checked by body");
        let t = self.shown();
        let blocks = record.header.tabletop.block_set.blocks();
        let renderer = self.reference_renderer.get_or_insert_with(|| {
            Renderer::new(blocks, REFERENCE, REFERENCE).expect("a valid size")
        });
        let key = (self.generation, reference.index_at(t));
        let texture = self
            .reference_picture
            .get(ui.ctx(), "reference frame", &key, || {
                color_image(&reference.picture(t, renderer, blocks))
            });
        ui.image((texture.id(), Vec2::splat(REFERENCE as f32)));
        ui.label(egui::RichText::new("reference").strong());
        ui.label(format!(
            "frame {}/{}{}",
            reference.index_at(t),
            reference.frames.len() - 1,
            if reference.staged.is_some() {
                ", its goal drawn"
            } else {
                ""
            }
        ));
    }

    fn heat_map(&mut self, ui: &mut egui::Ui, axis: usize) {
        let record = self.record.as_ref().expect("checked by show");
        let (steps, bins) = (record.steps.len(), record.header.bins);
        let key = (self.generation, steps);
        let texture = self.heat[axis].get(ui.ctx(), "heat", &key, || heat_image(record, axis));
        let name = ["x", "y"][axis];
        ui.label(format!(
            "π(a_{name} | o≤t, z): bins over ±{:.3} m (rows) by step (columns); brightness ∝ √p",
            bins.range
        ));
        let width = ui.available_width().clamp(200.0, 640.0);
        let (rect, _) = ui.allocate_exact_size(Vec2::new(width, 84.0), Sense::hover());
        let painter = ui.painter_at(rect);
        if steps == 0 {
            painter.rect_filled(rect, 0.0, ramp(0.0));
            return;
        }
        let uv = egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
        painter.image(texture.id(), rect, uv, Color32::WHITE);
        let x_of = |t: usize| rect.left() + (t as f32 + 0.5) / steps as f32 * rect.width();
        if let Some(d) = self.divergence().filter(|&d| d < steps) {
            painter.vline(
                x_of(d),
                rect.y_range(),
                Stroke::new(2.0, compare::DIVERGENCE),
            );
        }
        if self.shown() < steps {
            painter.vline(
                x_of(self.shown()),
                rect.y_range(),
                Stroke::new(1.5, Color32::WHITE),
            );
        }
    }
}

impl Panel for RolloutPanel {
    /// Whether the episode is still being set up or stepped to where it was asked.
    fn busy(&self) -> bool {
        let stepping = self.runner.is_some()
            && match &self.record {
                None => self.error.is_none(),
                Some(r) => !r.done && r.steps.len() < self.requested,
            };
        let other = self.counterpart.as_ref().is_some_and(Counterpart::busy);
        stepping || other || self.steering || self.export.is_some() || self.connecting.is_some()
    }
    /// Takes what worker threads finished (every frame, whichever panel is shown).
    fn poll(&mut self) {
        if let Some(other) = &mut self.counterpart {
            other.poll();
        }
        let Some(runner) = &self.runner else { return };
        let events: Vec<Event> = runner.events.try_iter().collect();
        for event in events {
            self.forward(&event);
            match event {
                Event::Started(record) => self.record = Some(*record),
                Event::Step(frame, state, step, done) => {
                    if let Some(r) = &mut self.record {
                        r.push(frame, state, step, done);
                    }
                }
                Event::Steered(steer) => {
                    if let Some(r) = &mut self.record {
                        r.truncate(steer.from);
                        r.steers.push(steer.clone());
                    }
                    self.cursor = steer.from;
                    self.generation += 1;
                    self.steering = false;
                    self.steered = Some(steer);
                }
                Event::Failed(e) => {
                    self.error = Some(e);
                    self.playing = false;
                }
                Event::SteerFailed(e) => {
                    self.error = Some(e);
                    self.steering = false;
                }
            }
        }
        if let Some(job) = &mut self.connecting
            && let Some(result) = job.poll()
        {
            self.connecting = None;
            match result {
                Ok(stream) => {
                    if let Some(r) = &self.record {
                        stream.send(Update::Record(Box::new(r.clone())));
                    }
                    self.error = Some(format!(
                        "streaming every step to the Rerun viewer at {}",
                        stream.addr
                    ));
                    self.stream = Some(stream);
                }
                Err(e) => self.error = Some(format!("Stream to Rerun: {e:#}")),
            }
        }
        if let Some(job) = &mut self.export
            && let Some(result) = job.poll()
        {
            self.export = None;
            match result {
                Ok(path) => self.error = Some(format!("wrote {}", path.display())),
                Err(e) => self.error = Some(format!("export failed: {e:#}")),
            }
        }
    }
}
