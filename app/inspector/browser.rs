//! The dataset browser: every episode with its family, label and instruction; the chosen
//! one played frame by frame (redrawn large from its stored states), split into the
//! training segments the checkpoint's config cuts it into.

use std::sync::Arc;

use egui::{Key, Vec2};
use groot_core::data::{Dataset, Episode};
use groot_core::env::tabletop::render::Renderer;
use groot_core::env::tabletop::scene::Scene;
use groot_core::env::tabletop::tasks::{Family, Objective};

use super::Panel;
use super::job::{Job, progress_ui};
use super::paint::{CachedTexture, color_image, label_colour};
use super::{Action, Shared};
use crate::video::{Staging, Video};

/// Side of the large frame, pixels.
const PICTURE: u32 = 320;

/// Which labels the list shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LabelFilter {
    /// Every episode.
    All,
    /// Labeled ones.
    Labeled,
    /// Unlabeled ones.
    Unlabeled,
}

/// The browser's state.
pub struct Browser {
    /// Only this family (None: all).
    pub family: Option<Family>,
    /// Only these labels.
    pub labels: LabelFilter,
    /// Only instructions containing this.
    pub search: String,
    /// The episode shown.
    pub selected: Option<usize>,
    /// The frame shown.
    pub cursor: usize,
    /// Draw the goal region.
    pub goal: bool,
    /// Playing.
    pub playing: bool,
    episode: Option<Arc<Episode>>,
    job: Option<Job<Episode>>,
    error: Option<String>,
    renderer: Option<Renderer>,
    picture: CachedTexture<(usize, usize, bool)>,
    last_advance: f64,
    data: Option<Arc<Dataset>>,
    repaint: Option<egui::Context>,
}

impl Default for Browser {
    fn default() -> Self {
        Self {
            family: None,
            labels: LabelFilter::All,
            search: String::new(),
            selected: None,
            cursor: 0,
            goal: true,
            playing: false,
            episode: None,
            job: None,
            error: None,
            renderer: None,
            picture: CachedTexture::default(),
            last_advance: 0.0,
            data: None,
            repaint: None,
        }
    }
}

impl Browser {
    /// The dataset changed: show its first episode.
    pub fn refresh(&mut self, shared: &Shared, repaint: Option<egui::Context>) {
        self.repaint = repaint;
        let same = match (&self.data, &shared.data) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            _ => false,
        };
        if !same {
            self.data = shared.data.clone();
            self.episode = None;
            self.selected = None;
            if self.data.is_some() {
                self.select(0, shared);
            }
        }
    }

    /// Loads episode `index` and shows it from its first frame.
    pub fn select(&mut self, index: usize, shared: &Shared) {
        let Some(data) = shared.data.clone() else {
            return;
        };
        self.data = Some(data.clone());
        self.selected = Some(index);
        self.cursor = 0;
        self.playing = false;
        self.job = Some(Job::spawn(
            format!("episode {index}"),
            self.repaint.clone(),
            move |w| {
                w.stage("reading", 0);
                data.episode(index)
            },
        ));
    }

    /// Draws the panel.
    pub fn show(&mut self, ui: &mut egui::Ui, shared: &Shared, actions: &mut Vec<Action>) {
        if self.repaint.is_none() {
            self.repaint = Some(ui.ctx().clone());
        }
        if self.data.is_none() && shared.data.is_some() {
            self.refresh(shared, Some(ui.ctx().clone()));
        }
        self.poll();
        let Some(data) = shared.data.clone() else {
            ui.label("Open a dataset (File ▸ Open…, or drop its directory on the window).");
            return;
        };
        self.keyboard(ui);
        self.play(ui);
        egui::Panel::left("episodes")
            .default_size(430.0)
            .resizable(true)
            .show(ui, |ui| self.list(ui, &data, shared));
        egui::CentralPanel::default().show(ui, |ui| self.player(ui, &data, shared, actions));
    }

    fn keyboard(&mut self, ui: &egui::Ui) {
        if ui.ctx().memory(|m| m.focused().is_some()) {
            return;
        }
        let last = self.episode.as_ref().map_or(0, |e| e.length());
        ui.input(|i| {
            if i.key_pressed(Key::Space) {
                self.playing = !self.playing;
            }
            if i.key_pressed(Key::ArrowRight) {
                self.cursor = (self.cursor + 1).min(last);
            }
            if i.key_pressed(Key::ArrowLeft) {
                self.cursor = self.cursor.saturating_sub(1);
            }
        });
    }

    fn play(&mut self, ui: &egui::Ui) {
        if !self.playing {
            return;
        }
        let last = self.episode.as_ref().map_or(0, |e| e.length());
        let now = ui.input(|i| i.time);
        if now - self.last_advance >= 0.1 {
            self.last_advance = now;
            if self.cursor >= last {
                self.playing = false;
            } else {
                self.cursor += 1;
            }
        }
        ui.ctx().request_repaint();
    }

    fn list(&mut self, ui: &mut egui::Ui, data: &Dataset, shared: &Shared) {
        ui.horizontal_wrapped(|ui| {
            let name = ui.label("family").id;
            egui::ComboBox::from_id_salt("browser family")
                .selected_text(self.family.map_or("all families", Family::name))
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut self.family, None, "all families");
                    for f in Family::ALL {
                        ui.selectable_value(&mut self.family, Some(f), f.name());
                    }
                })
                .response
                .labelled_by(name);
            ui.selectable_value(&mut self.labels, LabelFilter::All, "all");
            ui.selectable_value(&mut self.labels, LabelFilter::Labeled, "labeled");
            ui.selectable_value(&mut self.labels, LabelFilter::Unlabeled, "unlabeled");
        });
        ui.add(egui::TextEdit::singleline(&mut self.search).hint_text("instruction contains…"));
        let search = self.search.to_lowercase();
        let rows: Vec<usize> = data
            .manifest()
            .episodes
            .iter()
            .filter(|e| self.family.is_none_or(|f| e.family == f))
            .filter(|e| match self.labels {
                LabelFilter::All => true,
                LabelFilter::Labeled => e.labeled,
                LabelFilter::Unlabeled => !e.labeled,
            })
            .filter(|e| search.is_empty() || e.instruction.to_lowercase().contains(&search))
            .map(|e| e.index)
            .collect();
        ui.label(format!("{} of {} episodes", rows.len(), data.len()));
        let row_height = ui.text_style_height(&egui::TextStyle::Body) + 6.0;
        let mut clicked = None;
        egui::ScrollArea::vertical().show_rows(ui, row_height, rows.len(), |ui, range| {
            for &i in &rows[range] {
                let e = &data.manifest().episodes[i];
                let mark = if e.labeled { "●" } else { "○" };
                let text = egui::RichText::new(format!(
                    "{i:>4} {mark} {:>3} steps  {}",
                    e.length, e.instruction
                ));
                let response = ui
                    .selectable_label(self.selected == Some(i), text)
                    .on_hover_text(format!(
                        "{} · {}",
                        e.family,
                        if e.labeled { "labeled" } else { "label hidden" }
                    ));
                if response.clicked() {
                    clicked = Some(i);
                }
            }
        });
        if let Some(i) = clicked {
            self.select(i, shared);
        }
    }

    fn player(
        &mut self,
        ui: &mut egui::Ui,
        data: &Dataset,
        shared: &Shared,
        actions: &mut Vec<Action>,
    ) {
        if let Some(job) = &self.job {
            progress_ui(ui, job);
        }
        if let Some(e) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
        let Some(episode) = self.episode.clone() else {
            return;
        };
        let r = &episode.record;
        ui.heading(format!("episode {}", r.index));
        ui.label(egui::RichText::new(&r.instruction).strong());
        ui.horizontal(|ui| {
            ui.colored_label(
                label_colour(r.labeled),
                if r.labeled {
                    "labeled"
                } else {
                    "label hidden in training"
                },
            );
            ui.label(format!(
                "· {} · moves the {} · seed {} · {} steps · oracle {}",
                r.family,
                r.task.moved_block().full_name(),
                r.seed,
                r.length,
                if r.success { "succeeded" } else { "failed" }
            ));
        });
        ui.horizontal(|ui| {
            let play = if self.playing {
                "‖ pause"
            } else {
                "▶ play"
            };
            if ui.button(play).on_hover_text("space").clicked() {
                self.playing = !self.playing;
            }
            ui.add(egui::Slider::new(&mut self.cursor, 0..=r.length).text("frame (← →)"));
            ui.checkbox(&mut self.goal, "goal region");
        });
        self.cursor = self.cursor.min(r.length);
        self.frame(ui, data, &episode);
        let segment = shared.segment().max(1);
        self.segments(ui, &episode, segment, actions);
    }

    fn frame(&mut self, ui: &mut egui::Ui, data: &Dataset, episode: &Episode) {
        let blocks = data.manifest().block_set.blocks();
        let renderer = self
            .renderer
            .get_or_insert_with(|| Renderer::new(blocks, PICTURE, PICTURE).expect("a valid size"));
        let (t, goal) = (self.cursor, self.goal);
        let key = (episode.record.index, t, goal);
        let texture = self.picture.get(ui.ctx(), "browser frame", &key, || {
            let (Ok(now), Ok(start)) = (episode.state(t), episode.state(0)) else {
                return color_image(&episode.frame(t));
            };
            let (now, start) = (Scene::new(blocks, &now), Scene::new(blocks, &start));
            let frame = if goal {
                renderer.render_annotated(&now, &episode.record.task.region(&now, &start))
            } else {
                renderer.render(&now)
            };
            color_image(&frame)
        });
        ui.image((texture.id(), Vec2::splat(PICTURE as f32)));
        if t < episode.length() {
            let a = episode.action(t);
            ui.monospace(format!("action {t}: ({:+.3}, {:+.3}) m", a[0], a[1]));
        }
    }

    fn segments(
        &mut self,
        ui: &mut egui::Ui,
        episode: &Episode,
        segment: usize,
        actions: &mut Vec<Action>,
    ) {
        ui.label(format!(
            "training segments of {segment} steps (the checkpoint's config):"
        ));
        let length = episode.length();
        ui.horizontal_wrapped(|ui| {
            for start in (0..length).step_by(segment) {
                let end = (start + segment).min(length);
                let here = (start..end.max(start + 1)).contains(&self.cursor);
                if ui
                    .selectable_label(here, format!("[{start}, {end})"))
                    .clicked()
                {
                    self.cursor = start;
                }
            }
        });
        let current = self.cursor / segment * segment;
        ui.horizontal(|ui| {
            let index = episode.record.index;
            if ui
                .button("Use this segment as the rollout's instruction")
                .clicked()
            {
                let end = (current + segment).min(length);
                actions.push(Action::UseVideo(Video {
                    name: format!("episode {index} [{current}, {end})"),
                    frames: (current..=end).map(|t| episode.frame(t)).collect(),
                    staging: Staging::of_episode(episode, current..=end).ok(),
                }));
            }
            if ui.button("Use the whole episode").clicked() {
                actions.push(Action::UseVideo(Video {
                    name: format!("episode {index}"),
                    frames: (0..=length).map(|t| episode.frame(t)).collect(),
                    staging: Staging::of_episode(episode, 0..=length).ok(),
                }));
            }
            if ui.button("Use its sentence").clicked() {
                actions.push(Action::UseText(episode.record.instruction.clone()));
            }
        });
    }
}

impl Panel for Browser {
    /// Whether an episode is loading.
    fn busy(&self) -> bool {
        self.job.is_some()
    }
    /// Takes what worker threads finished (every frame, whichever panel is shown).
    fn poll(&mut self) {
        if let Some(job) = &mut self.job
            && let Some(result) = job.poll()
        {
            self.job = None;
            match result {
                Ok(e) => {
                    self.episode = Some(Arc::new(e));
                    self.error = None;
                }
                Err(e) => self.error = Some(format!("{e:#}")),
            }
        }
    }
}
