//! The latent explorer: mu of dataset videos (their first training segment) and of their
//! instructions, reduced to 2-D by t-SNE on a worker thread. Hover shows a clip, click
//! selects it (play it in the browser, or make it the rollout's instruction). A typed
//! sentence or a dropped video is embedded and placed by its nearest neighbours in z: at the
//! distance-weighted mean t-SNE position of its 5 nearest dataset latents. t-SNE is not
//! re-run for it, so the map does not move.

use std::collections::HashMap;
use std::sync::Arc;

use egui::{Color32, TextureHandle, Vec2};
use egui_plot::{Arrows, MarkerShape, Plot, PlotPoint, Points};
use groot_core::data::Dataset;
use groot_core::env::tabletop::tasks::Family;
use groot_core::model::Agent;
use groot_core::train::validate::HeldOut;

use super::job::{Job, progress_ui};
use super::latent_map::{Embedding, MapPoint, NEIGHBOURS, embed, map, place, write_csv, write_png};
use super::paint::{block_colour, color_image, family_colour, label_colour, ramp};
use super::{Action, Shared};
use crate::video::{Staging, Video};

/// Frames kept per clip for the hover preview.
const THUMBS: usize = 6;
/// How close (screen pixels) the pointer must be to a marker to hover it.
const HOVER_RADIUS: f32 = 10.0;

/// A latent added by the user.
pub struct Probe {
    /// "text: ..." or "video: ...".
    pub name: String,
    /// Where it lands on the map.
    pub xy: [f32; 2],
    /// A video (true) or a sentence.
    pub video: bool,
}

/// How markers are coloured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Colouring {
    /// By task family.
    Family,
    /// By the block the task moves.
    Block,
    /// Labeled or not.
    Label,
    /// Trained on by the checkpoint, or held out of its training.
    Split,
}

/// The explorer's state.
pub struct Explorer {
    /// Episodes embedded.
    pub episodes: usize,
    /// t-SNE perplexity.
    pub perplexity: f32,
    /// Marker colours.
    pub colouring: Colouring,
    /// Join each video to its own instruction.
    pub join: bool,
    /// The typed sentence to embed.
    pub sentence: String,
    embedding: Option<Arc<Embedding>>,
    job: Option<Job<Embedding>>,
    rerun: Option<Job<(Vec<[f32; 2]>, f32, f32)>>,
    probes: Vec<Probe>,
    probe_job: Option<Job<Probe>>,
    /// Where the rollout's latent is now, after a steer.
    steered: Option<Probe>,
    /// Where "Save map" writes (`.png` and `.csv` are put on it).
    pub export_stem: String,
    export_job: Option<Job<String>>,
    /// What the last save wrote.
    exported: Option<String>,
    hovered: Option<usize>,
    selected: Option<usize>,
    transform: Option<egui_plot::PlotTransform>,
    thumbs: HashMap<usize, Vec<TextureHandle>>,
    error: Option<String>,
    repaint: Option<egui::Context>,
    source: Option<(Agent, Option<Arc<HeldOut>>, Arc<Dataset>, usize)>,
}

impl Default for Explorer {
    fn default() -> Self {
        Self {
            episodes: 300,
            perplexity: 30.0,
            colouring: Colouring::Family,
            join: false,
            sentence: "push the red moon to the blue cube".into(),
            embedding: None,
            job: None,
            rerun: None,
            probes: Vec::new(),
            probe_job: None,
            steered: None,
            export_stem: "latent-map".into(),
            export_job: None,
            exported: None,
            hovered: None,
            selected: None,
            transform: None,
            thumbs: HashMap::new(),
            error: None,
            repaint: None,
            source: None,
        }
    }
}

impl Explorer {
    /// Whether embedding, t-SNE or a save is running.
    pub fn busy(&self) -> bool {
        self.job.is_some()
            || self.rerun.is_some()
            || self.probe_job.is_some()
            || self.export_job.is_some()
    }

    /// Selects marker `i` (as a click does).
    pub fn select(&mut self, i: usize) {
        self.selected = Some(i);
    }

    /// Where marker `i` was drawn in the last frame (for driving the panel headlessly).
    pub fn marker_on_screen(&self, i: usize) -> Option<egui::Pos2> {
        let (t, e) = (self.transform.as_ref()?, self.embedding.as_ref()?);
        let xy = e.xy.get(i)?;
        Some(t.position_from_point(&PlotPoint::new(xy[0], xy[1])))
    }

    /// The marker under the pointer in the last frame.
    pub fn hovered(&self) -> Option<usize> {
        self.hovered
    }

    /// The sentences and videos placed on the map.
    pub fn probes(&self) -> &[Probe] {
        &self.probes
    }

    /// The map, once computed.
    pub fn embedding(&self) -> Option<&Embedding> {
        self.embedding.as_deref()
    }

    /// The checkpoint or dataset changed: embed again when both are there.
    pub fn refresh(&mut self, shared: &Shared, repaint: Option<egui::Context>) {
        self.repaint = repaint;
        self.source = match (shared.checkpoint(), &shared.data) {
            (Some(c), Some(d)) => Some((
                c.agent.clone(),
                c.held_out.clone(),
                d.clone(),
                c.config.train.segment,
            )),
            _ => None,
        };
        self.compute();
    }

    /// Embeds and maps the first `episodes` episodes.
    pub fn compute(&mut self) {
        let Some((agent, held_out, data, segment)) = self.source.clone() else {
            return;
        };
        if let Some(job) = &self.job {
            job.cancel();
        }
        let n = self.episodes.clamp(1, data.len());
        let perplexity = self.perplexity;
        self.embedding = None;
        self.probes.clear();
        self.selected = None;
        self.thumbs.clear();
        self.error = None;
        self.job = Some(Job::spawn("latents", self.repaint.clone(), move |w| {
            embed(
                &agent,
                held_out.as_deref(),
                &data,
                n,
                segment,
                perplexity,
                w,
            )
        }));
    }

    /// Re-runs t-SNE alone at the current perplexity.
    fn rerun_tsne(&mut self) {
        let Some(e) = &self.embedding else { return };
        let mus: Vec<Vec<f32>> = e.points.iter().map(|p| p.mu.clone()).collect();
        let perplexity = self.perplexity;
        self.rerun = Some(Job::spawn("t-SNE", self.repaint.clone(), move |w| {
            map(&mus, perplexity, w)
        }));
    }

    /// Embeds a reference video and marks it on the map.
    pub fn embed_video(&mut self, video: &Video, shared: &Shared, repaint: Option<egui::Context>) {
        let frames = video.frames.clone();
        let name = format!("video: {}", video.name);
        self.probe(shared, repaint, name, true, move |a| {
            Ok(a.encode_video(&frames)?.mu)
        });
    }

    fn embed_sentence(&mut self, shared: &Shared) {
        let text = self.sentence.clone();
        let name = format!("text: {text}");
        let repaint = self.repaint.clone();
        self.probe(shared, repaint, name, false, move |a| {
            Ok(a.encode_text(&text)?.mu)
        });
    }

    fn probe(
        &mut self,
        shared: &Shared,
        repaint: Option<egui::Context>,
        name: String,
        video: bool,
        encode: impl FnOnce(&Agent) -> anyhow::Result<Vec<f32>> + Send + 'static,
    ) {
        let Some(checkpoint) = shared.checkpoint() else {
            self.error = Some("open a checkpoint to embed instructions".into());
            return;
        };
        let Some(embedding) = self.embedding.clone() else {
            self.error = Some("the map is not ready yet".into());
            return;
        };
        let agent = checkpoint.agent.clone();
        self.probe_job = Some(Job::spawn("embedding", repaint, move |w| {
            w.stage("encoding", 0);
            let mu = encode(&agent)?;
            Ok(Probe {
                xy: place(&embedding, &mu),
                name,
                video,
            })
        }));
    }

    /// Takes what worker threads finished (every frame, whichever panel is shown).
    pub fn poll(&mut self) {
        if let Some(job) = &mut self.job
            && let Some(result) = job.poll()
        {
            self.job = None;
            match result {
                Ok(e) => self.embedding = Some(Arc::new(e)),
                Err(e) => self.error = Some(format!("latents: {e:#}")),
            }
        }
        if let Some(job) = &mut self.rerun
            && let Some(result) = job.poll()
        {
            self.rerun = None;
            match (result, &self.embedding) {
                (Ok((xy, perplexity, seconds)), Some(old)) => {
                    let e = Embedding {
                        points: old.points.clone(),
                        xy,
                        clips: old.clips.clone(),
                        perplexity,
                        tsne_seconds: seconds,
                        retrieval: old.retrieval.clone(),
                        alignment: old.alignment.clone(),
                    };
                    self.embedding = Some(Arc::new(e));
                    self.probes.clear();
                    self.steered = None;
                }
                (Err(e), _) => self.error = Some(format!("t-SNE: {e:#}")),
                _ => {}
            }
        }
        if let Some(job) = &mut self.probe_job
            && let Some(result) = job.poll()
        {
            self.probe_job = None;
            match result {
                Ok(p) => self.probes.push(p),
                Err(e) => self.error = Some(format!("embedding: {e:#}")),
            }
        }
        if let Some(job) = &mut self.export_job
            && let Some(result) = job.poll()
        {
            self.export_job = None;
            match result {
                Ok(written) => self.exported = Some(written),
                Err(e) => self.error = Some(format!("save map: {e:#}")),
            }
        }
    }

    /// Marks where the rollout's steered latent `z` lands on the map (replacing the last
    /// mark), or forgets the mark when there is no map.
    pub fn mark_rollout_z(&mut self, said: &str, z: &[f32]) {
        self.steered = self.embedding.as_ref().map(|e| Probe {
            name: format!("rollout z: {said}"),
            xy: place(e, z),
            video: false,
        });
    }

    /// The rollout's steered latent on the map, if one is marked.
    pub fn rollout_mark(&self) -> Option<&Probe> {
        self.steered.as_ref()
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

    /// Draws the panel.
    pub fn show(&mut self, ui: &mut egui::Ui, shared: &Shared, actions: &mut Vec<Action>) {
        if self.repaint.is_none() {
            self.repaint = Some(ui.ctx().clone());
        }
        self.poll();
        self.controls(ui, shared);
        if let Some(job) = &self.job
            && progress_ui(ui, job)
        {
            self.job = None;
        }
        if let Some(job) = &self.rerun
            && progress_ui(ui, job)
        {
            self.rerun = None;
        }
        if let Some(e) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
        let Some(embedding) = self.embedding.clone() else {
            if self.source.is_none() {
                ui.label(shared.tabletop_hint("to map their latents"));
            }
            return;
        };
        ui.horizontal_top(|ui| {
            let side = ui
                .available_height()
                .min(ui.available_width() - 300.0)
                .max(200.0);
            ui.vertical(|ui| {
                ui.set_width(side);
                self.map(ui, &embedding, side);
            });
            ui.vertical(|ui| self.details(ui, &embedding, actions));
        });
    }

    fn controls(&mut self, ui: &mut egui::Ui, shared: &Shared) {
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
    }

    fn colour(&self, p: &MapPoint) -> Color32 {
        match self.colouring {
            Colouring::Family => family_colour(p.family),
            Colouring::Block => block_colour(p.block),
            Colouring::Label => label_colour(p.labeled),
            Colouring::Split => split_colour(p.trained),
        }
    }

    fn group(&self, p: &MapPoint) -> String {
        let kind = if p.video { "video" } else { "text" };
        match self.colouring {
            Colouring::Family => format!("{kind}: {}", p.family),
            Colouring::Block => format!("{kind}: {}", p.block.full_name()),
            Colouring::Label => format!(
                "{kind}: {}",
                if p.labeled { "labeled" } else { "unlabeled" }
            ),
            Colouring::Split => format!("{kind}: {}", split_name(p.trained)),
        }
    }

    fn map(&mut self, ui: &mut egui::Ui, e: &Embedding, side: f32) {
        let mut groups: Vec<Group> = Vec::new();
        for (p, xy) in e.points.iter().zip(&e.xy) {
            let name = self.group(p);
            let at = [f64::from(xy[0]), f64::from(xy[1])];
            match groups.iter_mut().find(|g| g.0 == name) {
                Some(g) => g.3.push(at),
                None => groups.push((name, self.colour(p), p.video, vec![at])),
            }
        }
        groups.sort_by(|a, b| a.0.cmp(&b.0));
        let videos = e.points.iter().filter(|p| p.video).count();
        let pairs: Vec<([f64; 2], [f64; 2])> = (0..videos)
            .map(|i| (e.xy[i], e.xy[videos + i]))
            .map(|(a, b)| ([a[0].into(), a[1].into()], [b[0].into(), b[1].into()]))
            .collect();
        let (join, selected) = (self.join, self.selected);
        let probes: Vec<(String, [f64; 2], bool)> = self
            .probes
            .iter()
            .map(|p| (p.name.clone(), [p.xy[0].into(), p.xy[1].into()], p.video))
            .collect();
        let steered = self
            .steered
            .as_ref()
            .map(|p| (p.name.clone(), [f64::from(p.xy[0]), f64::from(p.xy[1])]));
        legend(ui, &groups);
        let response = Plot::new("latent map")
            .width(side)
            .height(side.min(ui.available_height()))
            .data_aspect(1.0)
            .show_axes(false)
            .show(ui, |plot| {
                if join {
                    let (from, to): (Vec<[f64; 2]>, Vec<[f64; 2]>) = pairs.iter().copied().unzip();
                    plot.add(
                        Arrows::new("video ↔ text", from, to)
                            .tip_length(0.0)
                            .color(Color32::from_gray(170)),
                    );
                }
                for (name, colour, video, at) in groups {
                    let shape = if video {
                        MarkerShape::Circle
                    } else {
                        MarkerShape::Diamond
                    };
                    plot.add(
                        Points::new(name, at)
                            .shape(shape)
                            .color(colour)
                            .radius(3.5)
                            .filled(video),
                    );
                }
                if let Some(i) = selected {
                    let at = [f64::from(e.xy[i][0]), f64::from(e.xy[i][1])];
                    plot.add(
                        Points::new("selected", vec![at])
                            .shape(MarkerShape::Circle)
                            .radius(8.0)
                            .filled(false)
                            .color(Color32::WHITE),
                    );
                }
                for (name, at, video) in probes {
                    let shape = if video {
                        MarkerShape::Asterisk
                    } else {
                        MarkerShape::Cross
                    };
                    plot.add(
                        Points::new(name, vec![at])
                            .shape(shape)
                            .radius(10.0)
                            .color(Color32::from_rgb(230, 0, 120)),
                    );
                }
                if let Some((name, at)) = &steered {
                    plot.add(
                        Points::new(name.as_str(), vec![*at])
                            .shape(MarkerShape::Square)
                            .radius(7.0)
                            .filled(false)
                            .color(Color32::from_rgb(255, 215, 0)),
                    );
                }
                plot.pointer_coordinate().map(|p| plot.screen_from_plot(p))
            });
        self.transform = Some(response.transform);
        self.hovered = response.inner.and_then(|pointer| {
            nearest_on_screen(
                e,
                |xy| {
                    response
                        .transform
                        .position_from_point(&PlotPoint::new(xy[0], xy[1]))
                },
                pointer,
            )
        });
        if let Some(i) = self.hovered {
            if response.response.clicked() {
                self.selected = Some(i);
            }
            let point = &e.points[i];
            let thumbs = self.thumbs_for(ui.ctx(), e, point.episode);
            response.response.on_hover_ui_at_pointer(|ui| {
                ui.label(format!(
                    "episode {} ({})",
                    point.episode,
                    if point.video { "video" } else { "text" }
                ));
                ui.label(&point.instruction);
                ui.horizontal(|ui| {
                    for t in &thumbs {
                        ui.image((t.id(), Vec2::splat(72.0)));
                    }
                });
            });
        }
    }

    fn thumbs_for(
        &mut self,
        ctx: &egui::Context,
        e: &Embedding,
        episode: usize,
    ) -> Vec<TextureHandle> {
        self.thumbs
            .entry(episode)
            .or_insert_with(|| {
                let clip = e.clips.get(&episode).map(Vec::as_slice).unwrap_or(&[]);
                let picks = groot_core::model::config::subsample(clip.len(), THUMBS);
                picks
                    .iter()
                    .map(|&t| {
                        ctx.load_texture(
                            format!("thumb {episode} {t}"),
                            color_image(&clip[t]),
                            egui::TextureOptions::NEAREST,
                        )
                    })
                    .collect()
            })
            .clone()
    }

    fn details(&mut self, ui: &mut egui::Ui, e: &Embedding, actions: &mut Vec<Action>) {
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

fn nearest_on_screen(
    e: &Embedding,
    to_screen: impl Fn([f64; 2]) -> egui::Pos2,
    pointer: egui::Pos2,
) -> Option<usize> {
    e.xy.iter()
        .enumerate()
        .map(|(i, xy)| (i, to_screen([xy[0].into(), xy[1].into()]).distance(pointer)))
        .filter(|(_, d)| *d <= HOVER_RADIUS)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// One colour of the map: its name, colour, whether its points are videos, and where they lie.
type Group = (String, Color32, bool, Vec<[f64; 2]>);

/// The map's key, above the map so that it never covers a point: a filled circle for each
/// group of videos, a hollow diamond for each group of sentences, with how many points.
fn legend(ui: &mut egui::Ui, groups: &[Group]) {
    ui.horizontal_wrapped(|ui| {
        for (name, colour, video, at) in groups {
            // The marker's glyph in its colour and the name, one label that wraps whole.
            let mut job = egui::text::LayoutJob::default();
            let font = egui::FontId::proportional(11.0);
            let glyph = if *video { "● " } else { "◇ " };
            job.append(glyph, 0.0, egui::TextFormat::simple(font.clone(), *colour));
            let grey = ui.visuals().text_color();
            job.append(
                &format!("{name} ({})", at.len()),
                0.0,
                egui::TextFormat::simple(font, grey),
            );
            ui.add(egui::Label::new(job).wrap_mode(egui::TextWrapMode::Extend));
        }
    });
}

/// Whether video latents land among their own family's sentences: retrieval with chance
/// beside it, the confusion of video families by nearest-sentence family, and per family
/// the distance from a video to its own sentence against the other sentences.
fn alignment_view(ui: &mut egui::Ui, e: &Embedding) {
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

/// Where an episode stands for the checkpoint, in words.
fn split_name(trained: Option<bool>) -> &'static str {
    match trained {
        Some(true) => "trained on",
        Some(false) => "held out",
        None => "not known",
    }
}

fn split_colour(trained: Option<bool>) -> Color32 {
    match trained {
        Some(true) => Color32::from_rgb(150, 150, 150),
        Some(false) => Color32::from_rgb(0, 200, 170),
        None => Color32::from_rgb(200, 60, 200),
    }
}

/// A family's name in a few letters, for table headings.
fn short(f: Family) -> &'static str {
    match f {
        Family::BlockToBlock => "b2b",
        Family::BlockToAbsoluteLocation => "abs",
        Family::BlockToRelativeLocation => "rel",
        Family::BlockToBlockRelativeLocation => "b2b-rel",
        Family::Separate => "sep",
    }
}
