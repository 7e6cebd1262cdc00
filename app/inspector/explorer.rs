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
use groot_core::model::Agent;
use groot_core::run::HeldOut;

use super::Panel;
use super::job::{Job, progress_ui};
use super::latent_map::{Embedding, MapPoint, embed, map, place};
use super::paint::{block_colour, color_image, family_colour, label_colour};
use super::{Action, Checkpoint, Shared};
use crate::video::Video;

mod details;

mod controls;

mod compare;

pub use compare::{Layout, Which};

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
    /// The run whose map of the same episodes is drawn beside this one's.
    pub compare: Option<Arc<Checkpoint>>,
    other: Option<Arc<Embedding>>,
    other_job: Option<Job<Embedding>>,
    /// How the two maps share the panel.
    pub layout: Layout,
    /// Which map is drawn when they are toggled.
    pub which: Which,
    transform_b: Option<egui_plot::PlotTransform>,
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
            compare: None,
            other: None,
            other_job: None,
            layout: Layout::SideBySide,
            which: Which::A,
            transform_b: None,
        }
    }
}

impl Explorer {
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
        if let (Some(a), Some(b)) = (shared.checkpoint(), &self.compare)
            && Arc::ptr_eq(a, b)
        {
            self.compare = None;
        }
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
        let job = (agent, held_out, data, segment);
        self.job = Some(embed_job(
            "latents",
            self.repaint.clone(),
            job,
            n,
            perplexity,
        ));
        self.compute_other(n);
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
            if self.compare.is_some() {
                let name = shared.checkpoint().map_or(String::new(), |c| c.name());
                ui.vertical(|ui| self.compared_maps(ui, &embedding, &name, side));
            } else {
                ui.vertical(|ui| {
                    ui.set_width(side);
                    self.map(ui, &embedding, side, Which::A);
                });
            }
            ui.vertical(|ui| self.details(ui, &embedding, actions));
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

    fn map(&mut self, ui: &mut egui::Ui, e: &Embedding, side: f32, which: Which) {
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
        let id = match which {
            Which::A => "latent map",
            Which::B => "latent map B",
        };
        let response = Plot::new(id)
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
        match which {
            Which::A => self.transform = Some(response.transform),
            Which::B => self.transform_b = Some(response.transform),
        }
        let hovered = response.inner.and_then(|pointer| {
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
        // The maps hold the same episodes in the same order: hovering either marks both.
        if which == Which::A || hovered.is_some() {
            self.hovered = hovered;
        }
        if let Some(i) = hovered {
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

impl Panel for Explorer {
    /// Whether embedding, t-SNE or a save is running.
    fn busy(&self) -> bool {
        self.job.is_some()
            || self.rerun.is_some()
            || self.probe_job.is_some()
            || self.export_job.is_some()
            || self.other_job.is_some()
    }
    /// Takes what worker threads finished (every frame, whichever panel is shown).
    fn poll(&mut self) {
        self.poll_other();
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
}

/// Embeds and maps the first `n` episodes of `data` under `agent` (`held_out` its run's
/// split, `segment` its training segment) on a worker.
fn embed_job(
    name: &str,
    repaint: Option<egui::Context>,
    (agent, held_out, data, segment): (Agent, Option<Arc<HeldOut>>, Arc<Dataset>, usize),
    n: usize,
    perplexity: f32,
) -> Job<Embedding> {
    Job::spawn(name, repaint, move |w| {
        embed(
            &agent,
            held_out.as_deref(),
            &data,
            n,
            segment,
            perplexity,
            w,
        )
    })
}
