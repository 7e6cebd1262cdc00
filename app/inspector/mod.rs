//! The inspector (docs/design.md §9.2): a window onto a checkpoint and a dataset with five panels.
//! The app struct owns the panels and what they share (checkpoints, dataset, errors) and
//! does nothing else; every panel is a plain struct with `show`, so tests and
//! `groot screenshot` drive the same code through egui_kittest.

pub mod browser;
pub mod explorer;
pub mod headless;
pub mod job;
pub mod latent_map;
pub mod open;
pub mod paint;
pub mod returns;
pub mod rollout;
pub mod rollout_views;
pub mod runner;
pub mod spectrum;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use groot_core::data::Dataset;
use groot_core::data::atari::{AtariDataset, is_atari};
use groot_core::model::Agent;
use groot_core::model::config::Config;
use groot_core::run::{HeldOut, Run, read_state};
use groot_core::train::atari::{TrainedGames, is_atari_run, read_games};
use groot_core::train::run::{StepMetrics, read_metrics};
use groot_core::train::validate::{ValidationLine, read_validation};

use crate::video::{self, Source, Video};
use job::Job;

/// A loaded run: its latest checkpoint as an agent, its config and its training curves.
pub struct Checkpoint {
    /// The run directory.
    pub dir: PathBuf,
    /// The agent at its latest checkpoint.
    pub agent: Agent,
    /// Model and training config.
    pub config: Config,
    /// Optimiser steps the checkpoint has taken.
    pub step: usize,
    /// metrics.jsonl, one entry per step.
    pub metrics: Vec<StepMetrics>,
    /// validation.jsonl: held-out (and training-probe) scores every `val_every` steps.
    pub validation: Vec<ValidationLine>,
    /// The episodes the run held out of training (validation.json), when it wrote them.
    pub held_out: Option<Arc<HeldOut>>,
    /// Trained on Atari data: the return panel shows it, the tabletop panels do not.
    pub atari: bool,
    /// An Atari run's games and their return statistics (games.json), when it keeps them.
    pub games: Option<TrainedGames>,
}

impl Checkpoint {
    /// Loads the run at `dir`.
    pub fn load(dir: &Path) -> anyhow::Result<Self> {
        let run = Run::open(dir)?;
        let step = read_state(&run.require_checkpoint()?)?.step;
        let agent = Agent::load(dir)?;
        let metrics = read_metrics(dir)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            agent,
            config: run.config,
            step,
            metrics,
            validation: read_validation(dir),
            held_out: HeldOut::read(dir).ok().flatten().map(Arc::new),
            atari: is_atari_run(dir),
            games: read_games(dir)?,
        })
    }

    /// "name @ step".
    pub fn label(&self) -> String {
        format!("{} @ {}", self.name(), self.step)
    }

    /// The run's name: its directory's, or the folder's above for one called `run` (as
    /// the bundled demo's `assets/demo/run` is).
    pub fn name(&self) -> String {
        let name = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
        match name(&self.dir) {
            Some(n) if n == "run" => self.dir.parent().and_then(name).unwrap_or(n),
            Some(n) => n,
            None => self.dir.display().to_string(),
        }
    }
}

/// What the panels share.
#[derive(Default)]
pub struct Shared {
    /// Every checkpoint opened, in order.
    pub checkpoints: Vec<Arc<Checkpoint>>,
    /// Which of them acts, embeds and is scored first.
    pub active: usize,
    /// The tabletop dataset.
    pub data: Option<Arc<Dataset>>,
    /// The Atari dataset.
    pub atari: Option<Arc<AtariDataset>>,
}

impl Shared {
    /// The checkpoint that acts on the tabletop: the active one, unless it is an Atari run.
    pub fn checkpoint(&self) -> Option<&Arc<Checkpoint>> {
        self.checkpoints.get(self.active).filter(|c| !c.atari)
    }

    /// The active checkpoint when it is an Atari run.
    pub fn atari_checkpoint(&self) -> Option<&Arc<Checkpoint>> {
        self.checkpoints.get(self.active).filter(|c| c.atari)
    }

    /// What a tabletop panel says when it has nothing to show: `what` asks for a tabletop
    /// checkpoint and dataset, or says the active run is an Atari one.
    pub fn tabletop_hint(&self, what: &str) -> String {
        if self.atari_checkpoint().is_some() {
            return "The active checkpoint is an Atari run: see the Returns (Atari) tab, or pick a tabletop run in the checkpoint menu.".into();
        }
        format!(
            "Open a checkpoint and a dataset (File ▸ Open…, or drop them on the window) {what}."
        )
    }

    /// The open tabletop runs other than `acting`: what it can be compared with.
    pub fn others(&self, acting: Option<&Arc<Checkpoint>>) -> Vec<Arc<Checkpoint>> {
        let mut runs = self.tabletop_checkpoints();
        runs.retain(|c| !acting.is_some_and(|a| Arc::ptr_eq(a, c)));
        runs
    }

    /// The open tabletop runs (the spectrum compares them).
    pub fn tabletop_checkpoints(&self) -> Vec<Arc<Checkpoint>> {
        self.checkpoints
            .iter()
            .filter(|c| !c.atari)
            .cloned()
            .collect()
    }

    /// Frame size the active model expects (64 without one).
    pub fn image_size(&self) -> u32 {
        self.checkpoint()
            .map_or(64, |c| c.config.model.image_size as u32)
    }

    /// Steps per training segment (32 without a checkpoint).
    pub fn segment(&self) -> usize {
        self.checkpoint().map_or(32, |c| c.config.train.segment)
    }
}

/// The panels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tab {
    /// t-SNE of video and text latents.
    Explorer,
    /// R = BC/(BC+KL), BC against KL, training curves.
    Spectrum,
    /// The policy acting, step by step.
    Rollout,
    /// Episodes and segments of the dataset.
    Browser,
    /// An Atari run's latents by return, a return-instructed rollout, target against achieved.
    Returns,
}

impl Tab {
    /// Every tab, in menu order.
    pub const ALL: [Tab; 5] = [
        Tab::Explorer,
        Tab::Spectrum,
        Tab::Rollout,
        Tab::Browser,
        Tab::Returns,
    ];

    /// Its title.
    pub fn title(self) -> &'static str {
        match self {
            Tab::Explorer => "Latent explorer",
            Tab::Spectrum => "Spectrum",
            Tab::Rollout => "Rollout",
            Tab::Browser => "Dataset",
            Tab::Returns => "Returns (Atari)",
        }
    }

    /// Its name in file names ("explorer").
    pub fn slug(self) -> &'static str {
        match self {
            Tab::Explorer => "explorer",
            Tab::Spectrum => "spectrum",
            Tab::Rollout => "rollout",
            Tab::Browser => "dataset",
            Tab::Returns => "returns",
        }
    }
}

/// What a panel asks the app to do.
pub enum Action {
    /// Open a path (checkpoint, dataset or video).
    Open(PathBuf),
    /// Make this video the rollout's instruction and show the rollout.
    UseVideo(Video),
    /// Make this sentence the rollout's instruction and show the rollout.
    UseText(String),
    /// Show this dataset episode in the browser.
    ShowEpisode(usize),
    /// Show File ▸ Open….
    OpenDialog,
    /// Report an error in the window.
    Error(String),
}

enum Loaded {
    /// A run, with the place it was opened in.
    Checkpoint(Checkpoint, usize),
    Dataset(Dataset),
    Atari(AtariDataset),
    Video(Video),
}

/// The inspector.
pub struct Inspector {
    /// What the panels share.
    pub shared: Shared,
    /// The panel shown.
    pub tab: Tab,
    /// The latent explorer.
    pub explorer: explorer::Explorer,
    /// The spectrum.
    pub spectrum: spectrum::SpectrumPanel,
    /// The rollout stepper.
    pub rollout: rollout::RolloutPanel,
    /// The dataset browser.
    pub browser: browser::Browser,
    /// The return panel (Atari runs).
    pub returns: returns::ReturnsPanel,
    open: open::OpenDialog,
    loads: Vec<Job<Loaded>>,
    /// Paths opened so far (the next one's place in the run list).
    opened: usize,
    /// Each open run's place, in the order of `shared.checkpoints`.
    places: Vec<usize>,
    /// The run opened first at start-up: it acts once loaded, whichever finishes last.
    startup: Option<PathBuf>,
    errors: Vec<String>,
    status: String,
    repaint: Option<egui::Context>,
}

impl Inspector {
    /// An inspector that starts loading `paths` (checkpoints, datasets, videos) at once;
    /// `repaint` is woken by worker threads (None in headless tests that poll).
    pub fn new(paths: &[PathBuf], repaint: Option<egui::Context>) -> Self {
        let mut inspector = Self {
            shared: Shared::default(),
            tab: Tab::Rollout,
            explorer: explorer::Explorer::default(),
            spectrum: spectrum::SpectrumPanel::default(),
            rollout: rollout::RolloutPanel::default(),
            browser: browser::Browser::default(),
            returns: returns::ReturnsPanel::default(),
            open: open::OpenDialog::default(),
            loads: Vec::new(),
            opened: 0,
            places: Vec::new(),
            startup: paths
                .iter()
                .find(|p| p.join(groot_core::run::CONFIG_FILE).is_file())
                .cloned(),
            errors: Vec::new(),
            status: String::new(),
            repaint,
        };
        for path in paths {
            inspector.open_path(path.clone());
        }
        inspector
    }

    /// Errors shown in the window, oldest first.
    pub fn errors(&self) -> &[String] {
        &self.errors
    }

    /// Whether anything is still loading or computing.
    pub fn busy(&self) -> bool {
        !self.loads.is_empty() || self.panels().iter().any(|p| p.busy())
    }

    /// Every panel, in tab order.
    fn panels(&self) -> [&dyn Panel; 5] {
        [
            &self.explorer,
            &self.spectrum,
            &self.rollout,
            &self.browser,
            &self.returns,
        ]
    }

    fn panels_mut(&mut self) -> [&mut dyn Panel; 5] {
        [
            &mut self.explorer,
            &mut self.spectrum,
            &mut self.rollout,
            &mut self.browser,
            &mut self.returns,
        ]
    }

    /// Starts loading whatever `path` is; an unreadable path becomes an error in the window.
    pub fn open_path(&mut self, path: PathBuf) {
        let source = match video::classify(&path) {
            Ok(source) => source,
            Err(e) => return self.errors.push(format!("{e:#}")),
        };
        let size = self.shared.image_size();
        let name = format!("opening {}", path.display());
        let place = self.opened;
        self.opened += 1;
        let job = Job::spawn(name, self.repaint.clone(), move |w| {
            w.stage("reading", 0);
            Ok(match source {
                Source::Checkpoint(dir) => Loaded::Checkpoint(Checkpoint::load(&dir)?, place),
                Source::Dataset(dir) if is_atari(&dir) => Loaded::Atari(AtariDataset::open(&dir)?),
                Source::Dataset(dir) => Loaded::Dataset(Dataset::open(&dir)?),
                Source::Video(path) => Loaded::Video(video::load(&path, size)?),
            })
        });
        self.loads.push(job);
    }

    /// Draws one frame of the whole window into `ui`.
    pub fn show(&mut self, ui: &mut egui::Ui) {
        self.poll_loads();
        for panel in self.panels_mut() {
            panel.poll();
        }
        if let Some(steer) = self.rollout.take_steered() {
            self.explorer.mark_rollout_z(&steer.said, &steer.z);
        }
        self.take_dropped_files(ui.ctx());
        let mut actions = Vec::new();
        egui::Panel::top("menu").show(ui, |ui| self.top_bar(ui, &mut actions));
        egui::Panel::bottom("status").show(ui, |ui| self.status_bar(ui));
        egui::CentralPanel::default().show(ui, |ui| {
            self.error_banner(ui);
            match self.tab {
                Tab::Explorer => self.explorer.show(ui, &self.shared, &mut actions),
                Tab::Spectrum => self.spectrum.show(ui, &self.shared, &mut actions),
                Tab::Rollout => self.rollout.show(ui, &self.shared, &mut actions),
                Tab::Browser => self.browser.show(ui, &self.shared, &mut actions),
                Tab::Returns => self.returns.show(ui, &self.shared),
            }
        });
        if let Some(path) = self.open.show(ui.ctx()) {
            actions.push(Action::Open(path));
        }
        for action in actions {
            self.apply(action);
        }
    }

    fn apply(&mut self, action: Action) {
        match action {
            Action::Open(path) => self.open_path(path),
            Action::UseVideo(video) => {
                self.rollout.use_video(video);
                self.tab = Tab::Rollout;
            }
            Action::UseText(text) => {
                self.rollout.use_text(text);
                self.tab = Tab::Rollout;
            }
            Action::ShowEpisode(index) => {
                self.browser.select(index, &self.shared);
                self.tab = Tab::Browser;
            }
            Action::OpenDialog => self.open.open(),
            Action::Error(e) => self.errors.push(e),
        }
    }

    fn poll_loads(&mut self) {
        for (name, result) in job::finished(&mut self.loads) {
            match result {
                Ok(loaded) => self.loaded(loaded),
                Err(e) => self.errors.push(format!("{name}: {e:#}")),
            }
        }
        if self.loads.is_empty() {
            self.startup = None;
        }
    }

    fn loaded(&mut self, loaded: Loaded) {
        match loaded {
            Loaded::Checkpoint(c, place) => {
                let atari = c.atari;
                // Runs are listed in the order they were opened, however their loads finish;
                // the newest acts, except that at start-up the first one given does.
                let at = self.places.partition_point(|&p| p < place);
                self.places.insert(at, place);
                self.shared.checkpoints.insert(at, Arc::new(c));
                let first = self
                    .startup
                    .as_ref()
                    .and_then(|dir| self.shared.checkpoints.iter().position(|c| &c.dir == dir));
                self.shared.active = first.unwrap_or(at);
                if atari {
                    self.tab = Tab::Returns;
                }
                self.changed();
            }
            Loaded::Dataset(d) => {
                self.shared.data = Some(Arc::new(d));
                self.changed();
            }
            Loaded::Atari(d) => {
                self.shared.atari = Some(Arc::new(d));
                self.returns.refresh(&self.shared, self.repaint.clone());
            }
            Loaded::Video(v) => {
                self.status = format!("loaded video {} ({} frames)", v.name, v.frames.len());
                self.explorer
                    .embed_video(&v, &self.shared, self.repaint.clone());
                self.rollout.use_video(v);
            }
        }
    }

    /// The checkpoint or dataset changed: panels recompute what depends on them.
    fn changed(&mut self) {
        let repaint = self.repaint.clone();
        self.explorer.refresh(&self.shared, repaint.clone());
        self.spectrum.refresh(&self.shared, repaint.clone());
        self.rollout.refresh(&self.shared, repaint.clone());
        self.browser.refresh(&self.shared, repaint.clone());
        self.returns.refresh(&self.shared, repaint);
    }

    fn take_dropped_files(&mut self, ctx: &egui::Context) {
        let dropped: Vec<PathBuf> = ctx.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .collect()
        });
        for path in dropped {
            self.open_path(path);
        }
    }

    fn top_bar(&mut self, ui: &mut egui::Ui, actions: &mut Vec<Action>) {
        ui.horizontal(|ui| {
            ui.menu_button("File", |ui| {
                if ui.button("Open…").clicked() {
                    self.open.open();
                    ui.close();
                }
                if ui.button("Open the bundled demo").clicked() {
                    for path in demo_paths() {
                        actions.push(Action::Open(path));
                    }
                    ui.close();
                }
            });
            ui.separator();
            for tab in Tab::ALL {
                ui.selectable_value(&mut self.tab, tab, tab.title());
            }
            ui.separator();
            self.checkpoint_picker(ui);
            let data = match &self.shared.data {
                Some(d) => format!("data: {} ({} episodes)", short(d.dir()), d.len()),
                None => "data: none".into(),
            };
            ui.label(data);
            if let Some(d) = &self.shared.atari {
                ui.label(format!("Atari: {} ({} episodes)", short(d.dir()), d.len()));
            }
        });
    }

    fn checkpoint_picker(&mut self, ui: &mut egui::Ui) {
        let checkpoints = &self.shared.checkpoints;
        let Some(current) = checkpoints.get(self.shared.active) else {
            ui.label("checkpoint: none (File ▸ Open…, or drop a run directory)");
            return;
        };
        let mut active = self.shared.active;
        let name = ui.label("checkpoint").id;
        egui::ComboBox::from_id_salt("active checkpoint")
            .selected_text(current.label())
            .show_ui(ui, |ui| {
                for (i, c) in checkpoints.iter().enumerate() {
                    ui.selectable_value(&mut active, i, c.label());
                }
            })
            .response
            .labelled_by(name);
        if active != self.shared.active {
            self.shared.active = active;
            self.changed();
        }
    }

    fn status_bar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            for job in &self.loads {
                job::progress_ui(ui, job);
            }
            if self.loads.is_empty() {
                let hint = "drop a run, a dataset or a video on the window · rollout: space plays, ← → step";
                ui.weak(if self.status.is_empty() { hint } else { &self.status });
            }
        });
    }

    fn error_banner(&mut self, ui: &mut egui::Ui) {
        let mut dismissed = None;
        for (i, e) in self.errors.iter().enumerate() {
            ui.horizontal(|ui| {
                if ui.small_button("×").clicked() {
                    dismissed = Some(i);
                }
                ui.colored_label(ui.visuals().error_fg_color, e);
            });
        }
        if let Some(i) = dismissed {
            self.errors.remove(i);
        }
    }
}

impl eframe::App for Inspector {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }
}

/// A combo box labelled `label` that picks one of `others` or nothing; the new pick when the
/// user changed it (the rollout's "A/B with" and the explorer's "compare with").
pub fn run_picker(
    ui: &mut egui::Ui,
    label: &str,
    hover: &str,
    others: &[Arc<Checkpoint>],
    current: Option<&Arc<Checkpoint>>,
) -> Option<Option<Arc<Checkpoint>>> {
    let now = current.and_then(|c| others.iter().position(|o| Arc::ptr_eq(o, c)));
    let mut chosen = now;
    let shown = chosen.map_or("nothing".to_string(), |i| others[i].name());
    let name = ui.label(label).id;
    egui::ComboBox::from_id_salt(label)
        .selected_text(shown)
        .show_ui(ui, |ui| {
            ui.selectable_value(&mut chosen, None, "nothing");
            for (i, c) in others.iter().enumerate() {
                ui.selectable_value(&mut chosen, Some(i), c.name());
            }
        })
        .response
        .labelled_by(name)
        .on_hover_text(hover);
    (chosen != now).then(|| chosen.map(|i| others[i].clone()))
}

/// What the app asks of every panel each frame, whichever is shown.
pub trait Panel {
    /// Whether it is still loading or computing.
    fn busy(&self) -> bool;
    /// Takes what its worker threads finished.
    fn poll(&mut self);
}

/// A panel that steps through frames: the stepper keys drive it.
pub trait Stepper {
    /// Plays or pauses.
    fn toggle_play(&mut self);
    /// Pauses and shows the next step (`forward`) or the one before.
    fn step_by_one(&mut self, forward: bool);
}

/// Space plays or pauses `panel`, → and ← step it; none while a text field has focus.
pub fn stepper_keyboard(ui: &egui::Ui, panel: &mut impl Stepper) {
    let (space, right, left) = stepper_keys(ui);
    if space {
        panel.toggle_play();
    }
    if right || left {
        panel.step_by_one(right);
    }
}

/// The stepper keys pressed this frame, (space, →, ←); none while a text field has focus.
pub fn stepper_keys(ui: &egui::Ui) -> (bool, bool, bool) {
    if ui.ctx().memory(|m| m.focused().is_some()) {
        return (false, false, false);
    }
    ui.input(|i| {
        (
            i.key_pressed(egui::Key::Space),
            i.key_pressed(egui::Key::ArrowRight),
            i.key_pressed(egui::Key::ArrowLeft),
        )
    })
}

/// Fonts: egui's defaults, with Hack (already bundled for monospace) behind Ubuntu in the
/// proportional family too, for the arrows and shapes the panels use (▶ ◀ ● ◆ ‖ ∝ ↔).
pub fn install_fonts(ctx: &egui::Context) {
    let mut fonts = egui::FontDefinitions::default();
    if let Some(family) = fonts.families.get_mut(&egui::FontFamily::Proportional) {
        family.insert(1.min(family.len()), "Hack".to_owned());
    }
    ctx.set_fonts(fonts);
}

/// The bundled demo's run and dataset (assets/demo), found next to the working directory
/// or the source tree this binary was built from.
pub fn demo_paths() -> Vec<PathBuf> {
    let roots = [
        PathBuf::from("assets/demo"),
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/demo")),
    ];
    let root = roots
        .iter()
        .find(|r| r.join("run").is_dir())
        .unwrap_or(&roots[1]);
    vec![root.join("run"), root.join("data")]
}

/// The last two components of a path, for labels.
pub fn short(path: &Path) -> String {
    let parts: Vec<_> = path.components().rev().take(2).collect();
    parts
        .iter()
        .rev()
        .map(|c| c.as_os_str().to_string_lossy())
        .collect::<Vec<_>>()
        .join("/")
}
