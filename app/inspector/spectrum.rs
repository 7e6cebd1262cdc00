//! The spectrum panel (paper section 2.2): per dataset segment, BC under the posterior's
//! mean, KL(posterior || prior) and R = BC/(BC+KL), for every open checkpoint side by side;
//! and the training curves from each run's metrics.jsonl.

use std::path::PathBuf;
use std::sync::Arc;

use egui_plot::{Bar, BarChart, Legend, Line, Plot, Points};
use groot_core::data::Dataset;
use groot_core::train::batch::Corpus;
use groot_core::train::run::StepMetrics;
use groot_core::train::spectrum::{Coverage, SegmentPoint, spectrum};

use super::Panel;
use super::job::{Job, Worker, finished, progress_ui};
use super::paint::{PALETTE, label_colour};
use super::{Action, Checkpoint, Shared};

/// Segments scored per forward pass.
const BATCH: usize = 16;
/// Bins of the R histogram.
const BINS: usize = 24;
/// One checkpoint's spectrum.
pub struct Scores {
    /// The run directory.
    pub dir: PathBuf,
    /// "name @ step".
    pub label: String,
    /// One point per segment.
    pub points: Vec<SegmentPoint>,
}

/// A training curve to draw.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Curve {
    /// BC per action (nats).
    BcPerAction,
    /// KL of unlabeled segments.
    Kl,
    /// R of unlabeled segments.
    R,
    /// Alignment NLL of labeled segments.
    AlignNll,
    /// The batch loss.
    Loss,
}

impl Curve {
    const ALL: [Curve; 5] = [
        Curve::BcPerAction,
        Curve::Kl,
        Curve::R,
        Curve::AlignNll,
        Curve::Loss,
    ];

    fn title(self) -> &'static str {
        match self {
            Curve::BcPerAction => "BC per action",
            Curve::Kl => "KL",
            Curve::R => "R = BC/(BC+KL)",
            Curve::AlignNll => "alignment NLL",
            Curve::Loss => "loss",
        }
    }

    fn value(self, m: &StepMetrics) -> Option<f32> {
        match self {
            Curve::BcPerAction => Some(m.bc_per_step),
            Curve::Kl => m.kl,
            Curve::R => m.r,
            Curve::AlignNll => m.align_nll,
            Curve::Loss => Some(m.loss),
        }
    }
}

/// The spectrum panel's state.
pub struct SpectrumPanel {
    /// Episodes whose first segment is scored.
    pub episodes: usize,
    /// The curve drawn.
    pub curve: Curve,
    /// Moving-average window of the curves, steps.
    pub smoothing: usize,
    scores: Vec<Arc<Scores>>,
    jobs: Vec<Job<Scores>>,
    errors: Vec<String>,
    repaint: Option<egui::Context>,
    checkpoints: Vec<Arc<Checkpoint>>,
    data: Option<Arc<Dataset>>,
}

impl Default for SpectrumPanel {
    fn default() -> Self {
        Self {
            episodes: 200,
            curve: Curve::BcPerAction,
            smoothing: 50,
            scores: Vec::new(),
            jobs: Vec::new(),
            errors: Vec::new(),
            repaint: None,
            checkpoints: Vec::new(),
            data: None,
        }
    }
}

impl SpectrumPanel {
    /// The spectra computed so far.
    pub fn scores(&self) -> &[Arc<Scores>] {
        &self.scores
    }

    /// Checkpoints or dataset changed: score what is not scored yet.
    pub fn refresh(&mut self, shared: &Shared, repaint: Option<egui::Context>) {
        self.repaint = repaint;
        let data_changed = match (&self.data, &shared.data) {
            (Some(a), Some(b)) => !Arc::ptr_eq(a, b),
            (a, b) => a.is_some() != b.is_some(),
        };
        if data_changed {
            self.scores.clear();
        }
        self.checkpoints = shared.tabletop_checkpoints();
        self.data = shared.data.clone();
        self.score(false);
    }

    fn score(&mut self, again: bool) {
        let Some(data) = self.data.clone() else {
            return;
        };
        if again {
            self.jobs.iter().for_each(Job::cancel);
            self.jobs.clear();
            self.scores.clear();
        }
        for c in &self.checkpoints {
            let label = c.label();
            let known = self
                .scores
                .iter()
                .any(|s| s.label == label && s.dir == c.dir)
                || self.jobs.iter().any(|j| j.name == label);
            if known {
                continue;
            }
            let (c, data, n) = (c.clone(), data.clone(), self.episodes);
            self.jobs
                .push(Job::spawn(label.clone(), self.repaint.clone(), move |w| {
                    score(&c, &data, n, w)
                }));
        }
    }

    /// Draws the panel.
    pub fn show(&mut self, ui: &mut egui::Ui, shared: &Shared, actions: &mut Vec<Action>) {
        self.poll();
        if shared.checkpoints.iter().filter(|c| !c.atari).count() != self.checkpoints.len() {
            self.refresh(shared, Some(ui.ctx().clone()));
        }
        ui.horizontal_wrapped(|ui| {
            let name = ui.label("episodes (first segment of each)").id;
            let limit = shared.data.as_ref().map_or(4, |d| d.len().max(4));
            ui.add(egui::DragValue::new(&mut self.episodes).range(4..=limit))
                .labelled_by(name);
            if ui.button("Score again").clicked() {
                self.score(true);
            }
            if ui
                .button("Add a checkpoint…")
                .on_hover_text(
                    "opens another run to compare (File ▸ Open…, or drop it on the window)",
                )
                .clicked()
            {
                actions.push(Action::OpenDialog);
            }
        });
        self.jobs.retain(|job| !progress_ui(ui, job));
        for e in &self.errors {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
        if self.data.is_none() || self.checkpoints.is_empty() {
            ui.label(shared.tabletop_hint(
                "to score their segments; every checkpoint opened is shown side by side",
            ));
        }
        egui::ScrollArea::vertical().show(ui, |ui| {
            if !self.scores.is_empty() {
                summary(ui, &self.scores);
                ui.separator();
                self.per_checkpoint(ui);
                ui.separator();
            }
            self.curves(ui);
            ui.separator();
            self.validation(ui);
        });
    }

    fn per_checkpoint(&self, ui: &mut egui::Ui) {
        let (lo, hi) = r_range(&self.scores);
        ui.columns(self.scores.len(), |columns| {
            for (ui, s) in columns.iter_mut().zip(&self.scores) {
                ui.strong(&s.label);
                ui.label("R = BC/(BC+KL) per segment");
                histogram(ui, s, lo, hi);
                ui.label("BC (nats, summed over the segment) against KL");
                scatter(ui, s);
                ui.label("What z is worth: BC gain per action of the posterior over the prior's z and over another episode's, against R");
                gain(ui, s);
            }
        });
    }

    /// Held-out BC per action under each z, against the training probe, as the runs logged
    /// them (validation.jsonl), one plot per checkpoint.
    fn validation(&self, ui: &mut egui::Ui) {
        ui.strong("Held-out BC per action under each z (validation.jsonl; dashed: the same scores on training episodes)");
        let runs: Vec<&Arc<Checkpoint>> = self
            .checkpoints
            .iter()
            .filter(|c| !c.validation.is_empty())
            .collect();
        if runs.is_empty() {
            ui.weak("no validation.jsonl in the open runs");
            return;
        }
        ui.columns(runs.len(), |columns| {
            for (ui, c) in columns.iter_mut().zip(&runs) {
                ui.label(c.label());
                validation_plot(ui, c);
            }
        });
    }

    fn curves(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let name = ui.strong("Training curves (metrics.jsonl)").id;
            egui::ComboBox::from_id_salt("curve")
                .selected_text(self.curve.title())
                .show_ui(ui, |ui| {
                    for c in Curve::ALL {
                        ui.selectable_value(&mut self.curve, c, c.title());
                    }
                })
                .response
                .labelled_by(name);
            ui.add(
                egui::Slider::new(&mut self.smoothing, 1..=500)
                    .text("moving average (steps)")
                    .logarithmic(true),
            );
        });
        let (curve, window) = (self.curve, self.smoothing);
        Plot::new("curves")
            .height(220.0)
            .legend(Legend::default())
            .x_axis_label("step")
            .show(ui, |plot| {
                for (i, c) in self.checkpoints.iter().enumerate() {
                    let series = smooth(&c.metrics, curve, window);
                    let colour = PALETTE[i % PALETTE.len()];
                    plot.line(Line::new(c.label(), series).color(colour));
                }
            });
    }
}

/// Scores the first segment of the first `n` episodes with `c`.
fn score(c: &Checkpoint, data: &Dataset, n: usize, w: &Worker) -> anyhow::Result<Scores> {
    w.stage("reading episodes", 0);
    let dataset = Dataset::open(data.dir())?;
    let dataset = match c.config.train.label_fraction {
        Some(f) => dataset.with_label_fraction(f)?,
        None => dataset,
    };
    let indices: Vec<usize> = (0..n.min(dataset.len())).collect();
    let agent = &c.agent;
    let corpus = Corpus::load_episodes(&dataset, agent.tokenizer(), agent.config(), &indices)?;
    w.stage("scoring segments", indices.len());
    let mut points = Vec::with_capacity(indices.len());
    let device = burn::tensor::Device::flex();
    for chunk in indices.chunks(BATCH) {
        w.check()?;
        let segment = c.config.train.segment;
        points.extend(spectrum(
            agent.model(),
            agent.config(),
            &corpus,
            chunk,
            segment,
            Coverage::First,
            BATCH,
            &device,
        ));
        w.set_done(points.len());
    }
    Ok(Scores {
        dir: c.dir.clone(),
        label: c.label(),
        points,
    })
}

fn summary(ui: &mut egui::Ui, scores: &[Arc<Scores>]) {
    egui::Grid::new("spectrum summary")
        .striped(true)
        .show(ui, |ui| {
            for h in [
                "checkpoint",
                "segments",
                "",
                "BC/action",
                "prior z",
                "shuffled z",
                "KL",
                "R",
            ] {
                ui.strong(h);
            }
            ui.end_row();
            for s in scores {
                for labeled in [true, false] {
                    let mine: Vec<&SegmentPoint> =
                        s.points.iter().filter(|p| p.labeled == labeled).collect();
                    if mine.is_empty() {
                        continue;
                    }
                    let steps = mine.iter().map(|p| p.len).sum::<usize>().max(1) as f32;
                    let mean = |f: fn(&SegmentPoint) -> f32| {
                        mine.iter().map(|p| f(p)).sum::<f32>() / mine.len() as f32
                    };
                    let per = |f: fn(&SegmentPoint) -> f32| {
                        mine.iter().map(|p| f(p)).sum::<f32>() / steps
                    };
                    ui.label(&s.label);
                    ui.label(mine.len().to_string());
                    ui.colored_label(
                        label_colour(labeled),
                        if labeled { "labeled" } else { "unlabeled" },
                    );
                    ui.monospace(format!("{:.3}", per(|p| p.bc)));
                    ui.monospace(format!("{:.3}", per(|p| p.bc_prior)));
                    ui.monospace(format!("{:.3}", per(|p| p.bc_shuffled)));
                    ui.monospace(format!("{:.3}", mean(|p| p.kl)));
                    ui.monospace(format!("{:.4}", mean(|p| p.r)));
                    ui.end_row();
                }
            }
        });
}

/// The range the histograms share: every open checkpoint's R, widened when all are equal.
fn r_range(scores: &[Arc<Scores>]) -> (f32, f32) {
    let rs = scores.iter().flat_map(|s| s.points.iter().map(|p| p.r));
    let (lo, hi) = rs.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), r| {
        (lo.min(r), hi.max(r))
    });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-4 {
        (lo - 5e-3, hi + 5e-3)
    } else {
        (lo, hi)
    }
}

/// Counts of R in `BINS` equal bins over [lo, hi].
pub fn bin_counts(rs: impl Iterator<Item = f32>, lo: f32, hi: f32) -> Vec<usize> {
    let mut counts = vec![0; BINS];
    let width = (hi - lo) / BINS as f32;
    for r in rs {
        let i = (((r - lo) / width).floor().max(0.0) as usize).min(BINS - 1);
        counts[i] += 1;
    }
    counts
}

fn histogram(ui: &mut egui::Ui, s: &Scores, lo: f32, hi: f32) {
    let width = f64::from((hi - lo) / BINS as f32);
    let chart = |labeled: bool| {
        let counts = bin_counts(
            s.points
                .iter()
                .filter(|p| p.labeled == labeled)
                .map(|p| p.r),
            lo,
            hi,
        );
        let bars = counts
            .iter()
            .enumerate()
            .map(|(i, &c)| {
                let centre = f64::from(lo) + (i as f64 + 0.5) * width;
                let shift = if labeled { -0.2 } else { 0.2 } * width;
                Bar::new(centre + shift, c as f64).width(width * 0.4)
            })
            .collect();
        let name = if labeled { "labeled" } else { "unlabeled" };
        BarChart::new(name, bars).color(label_colour(labeled))
    };
    small_plot(format!("r histogram {}", s.label), 180.0, "R", None).show(ui, |plot| {
        plot.add(chart(true));
        plot.add(chart(false));
    });
}

fn scatter(ui: &mut egui::Ui, s: &Scores) {
    small_plot(format!("bc kl {}", s.label), 180.0, "KL", Some("BC")).show(ui, |plot| {
        for labeled in [true, false] {
            let at: Vec<[f64; 2]> = s
                .points
                .iter()
                .filter(|p| p.labeled == labeled)
                .map(|p| [f64::from(p.kl), f64::from(p.bc)])
                .collect();
            let name = if labeled { "labeled" } else { "unlabeled" };
            plot.add(
                Points::new(name, at)
                    .color(label_colour(labeled))
                    .radius(2.5),
            );
        }
    });
}

/// Per segment: (BC under the prior's z - BC under the posterior) / steps and the same
/// against a shuffled posterior, at the segment's R.
fn gain(ui: &mut egui::Ui, s: &Scores) {
    small_plot(
        format!("gain {}", s.label),
        180.0,
        "R",
        Some("nats per action"),
    )
    .show(ui, |plot| {
        let per_action =
            |p: &SegmentPoint, other: f32| f64::from((other - p.bc) / p.len.max(1) as f32);
        let over_prior: Vec<[f64; 2]> = s
            .points
            .iter()
            .map(|p| [f64::from(p.r), per_action(p, p.bc_prior)])
            .collect();
        let over_shuffled: Vec<[f64; 2]> = s
            .points
            .iter()
            .map(|p| [f64::from(p.r), per_action(p, p.bc_shuffled)])
            .collect();
        plot.add(
            Points::new("over the prior", over_prior)
                .color(PALETTE[0])
                .radius(2.5),
        );
        plot.add(
            Points::new("over a shuffled posterior", over_shuffled)
                .color(PALETTE[1])
                .shape(egui_plot::MarkerShape::Diamond)
                .radius(2.5),
        );
        plot.hline(egui_plot::HLine::new("no gain", 0.0).color(egui::Color32::GRAY));
    });
}

/// The validation curves of one run: posterior, prior, shuffled posterior, sentence and
/// another sentence on held-out episodes (solid) and on the training probe (dashed).
fn validation_plot(ui: &mut egui::Ui, c: &Checkpoint) {
    type Pick = fn(&groot_core::train::spectrum::SpectrumSummary) -> f32;
    let series: [(&str, Pick); 5] = [
        ("posterior", |s| s.bc),
        ("prior", |s| s.bc_prior),
        ("shuffled posterior", |s| s.bc_shuffled),
        ("sentence", |s| s.bc_text),
        ("another sentence", |s| s.bc_text_shuffled),
    ];
    small_plot(
        format!("validation {}", c.label()),
        200.0,
        "step",
        Some("BC per action"),
    )
    .show(ui, |plot| {
        for (k, (name, pick)) in series.iter().enumerate() {
            for split in ["validation", "training"] {
                let at: Vec<[f64; 2]> = c
                    .validation
                    .iter()
                    .filter(|l| l.split == split)
                    .map(|l| [(l.step + 1) as f64, f64::from(pick(&l.all))])
                    .collect();
                let line =
                    Line::new(format!("{name} ({split})"), at).color(PALETTE[k % PALETTE.len()]);
                plot.line(if split == "training" {
                    line.style(egui_plot::LineStyle::dashed_dense())
                } else {
                    line
                });
            }
        }
    });
}

/// A per-checkpoint plot of the panel: its height, axis labels and a legend; the page
/// scrolls, not the plot.
fn small_plot(id: String, height: f32, x: &str, y: Option<&str>) -> Plot<'static> {
    let plot = Plot::new(id)
        .height(height)
        .legend(Legend::default())
        .x_axis_label(x)
        .allow_scroll(false);
    match y {
        Some(y) => plot.y_axis_label(y),
        None => plot,
    }
}

/// A moving average of `curve` over `window` logged steps.
fn smooth(metrics: &[StepMetrics], curve: Curve, window: usize) -> Vec<[f64; 2]> {
    let values: Vec<(usize, f32)> = metrics
        .iter()
        .filter_map(|m| Some((m.step, curve.value(m)?)))
        .collect();
    let mut out = Vec::with_capacity(values.len());
    let mut sum = 0.0f64;
    for (i, &(step, v)) in values.iter().enumerate() {
        sum += f64::from(v);
        if i >= window {
            sum -= f64::from(values[i - window].1);
        }
        let n = (i + 1).min(window) as f64;
        out.push([step as f64, sum / n]);
    }
    out
}

impl Panel for SpectrumPanel {
    /// Whether any checkpoint is being scored.
    fn busy(&self) -> bool {
        !self.jobs.is_empty()
    }
    /// Takes what worker threads finished (every frame, whichever panel is shown).
    fn poll(&mut self) {
        for (name, result) in finished(&mut self.jobs) {
            match result {
                Ok(s) => self.scores.push(Arc::new(s)),
                Err(e) => self.errors.push(format!("{name}: {e:#}")),
            }
        }
    }
}
