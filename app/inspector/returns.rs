//! The return panel, for Atari runs (docs/design.md, Atari): the latent map of reference
//! episodes coloured by their normalised return, with e(z | r) for a ladder of returns placed
//! on it; a return slider as the instruction of a rollout played in ALE and stepped frame by
//! frame; and the target-against-achieved plot of an evaluation run from the panel or read
//! from `groot eval --json`. Playing needs the `atari` cargo feature; the map does not.

use std::path::Path;
use std::sync::Arc;

use groot_core::data::atari::{AtariDataset, GameRecord};
use groot_core::env::atari::Game;
use groot_core::eval::returns::{Played, ReturnColumn, ReturnInstruction};

use super::job::{Job, Worker, progress_ui};
use super::latent_map::place_among;
use super::paint::CachedTexture;
use super::{Checkpoint, Shared};
use super::{Panel, Stepper};

mod results;
use results::*;
pub use results::{read_results, spearman_lines};

mod map;
use map::*;

mod frames;

/// Normalised returns the colour ramp spans (beyond them it saturates).
const LEVELS: (f64, f64) = (-2.0, 2.0);
/// The returns e(z | r) is drawn at on the map.
const LADDER: [f32; 9] = [-2.0, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0];
/// Screen pixels per observation pixel.
const ZOOM: f32 = 4.0;

/// One reference episode on the map.
#[derive(Clone, Debug)]
pub struct ReturnPoint {
    /// Dataset episode.
    pub episode: usize,
    /// Its game.
    pub game: Game,
    /// Its normalised return.
    pub level: f64,
    /// e(z | o_1:N): the mean.
    pub mu: Vec<f32>,
}

/// The map: reference latents, their t-SNE, and where e(z | r) lands for each r of the ladder.
pub struct ReturnMap {
    /// The reference episodes.
    pub points: Vec<ReturnPoint>,
    /// Their t-SNE coordinates.
    pub xy: Vec<[f32; 2]>,
    /// (r, where e(z | r) lands), for each r of [`LADDER`].
    pub ladder: Vec<(f32, [f32; 2])>,
    /// Which episodes: the run's held-out ones, or (when it names another dataset) all.
    pub which: &'static str,
    /// t-SNE's perplexity and seconds.
    pub tsne: (f32, f32),
}

impl ReturnMap {
    /// Where a latent lands: among its nearest reference latents in z.
    pub fn place(&self, mu: &[f32]) -> [f32; 2] {
        let mus: Vec<&[f32]> = self.points.iter().map(|p| p.mu.as_slice()).collect();
        place_among(&mus, &self.xy, mu)
    }
}

/// A rollout played from the panel.
pub struct Shown {
    /// Its game.
    pub game: Game,
    /// What the agent was told, in words.
    pub told: String,
    /// Every observation, action and reward.
    pub played: Played,
    /// The achieved return, normalised by the run's statistics of the game.
    pub normalised: f64,
}

impl Shown {
    fn observations(&self) -> usize {
        self.played.observations.len()
    }
}

/// What the panel works from: the active Atari run, its games and the dataset to map.
#[derive(Clone)]
struct Source {
    checkpoint: Arc<Checkpoint>,
    games: Vec<GameRecord>,
    max_steps: usize,
    data: Option<Arc<AtariDataset>>,
}

/// How the panel plays: the game, the seed (a rollout's environment seed; an evaluation's,
/// as `groot eval --seed`), sampling or greedy, the step cap.
#[derive(Clone, Copy)]
#[cfg_attr(not(feature = "atari"), allow(dead_code))]
struct How {
    game: Game,
    seed: u64,
    greedy: bool,
    max_steps: usize,
}

impl How {
    #[cfg(feature = "atari")]
    fn eval(
        &self,
        targets: Vec<f64>,
        rollouts: usize,
    ) -> anyhow::Result<groot_core::eval::atari::ReturnEval> {
        Ok(groot_core::eval::atari::ReturnEval {
            roms: groot_core::env::atari::RomDir::resolve(None)?,
            games: vec![self.game],
            targets,
            rollouts,
            max_steps: self.max_steps,
            seed: self.seed,
            greedy: self.greedy,
        })
    }
}

/// The panel's state.
pub struct ReturnsPanel {
    /// The game played and evaluated (index into the run's games).
    pub game: usize,
    /// The desired normalised return of the next rollout.
    pub target: f32,
    /// Tell the agent nothing (the prior of the first observation) instead of the target.
    pub no_instruction: bool,
    /// Environment seed of the next rollout; an evaluation's seed (`groot eval --seed`),
    /// whose k-th rollout is played from `rollout_seed(seed, k)`.
    pub seed: u64,
    /// Act on the most probable action instead of sampling.
    pub greedy: bool,
    /// Rollouts per game and target of the panel's evaluation.
    pub rollouts: usize,
    /// Step cap of the panel's rollouts and evaluation (0: the run's data's cap).
    pub max_steps: usize,
    /// A `groot eval --json` file to plot.
    pub results_path: String,
    source: Option<Source>,
    map: Option<Arc<ReturnMap>>,
    map_job: Option<Job<ReturnMap>>,
    shown: Option<Shown>,
    play_job: Option<Job<Shown>>,
    cursor: usize,
    playing: bool,
    last_advance: f64,
    picture: CachedTexture<(usize, usize)>,
    generation: usize,
    results: Vec<ReturnColumn>,
    /// `spearman_lines` of `results`, made once when they are set (the bootstrap is not
    /// cheap enough for every frame).
    results_lines: Vec<String>,
    eval_job: Option<Job<Vec<ReturnColumn>>>,
    error: Option<String>,
    repaint: Option<egui::Context>,
    /// The run and dataset the panel was last refreshed on (`opened`: refreshed at all).
    opened: bool,
    run: Option<Arc<Checkpoint>>,
    data: Option<Arc<AtariDataset>>,
    /// Where the slider's target lands on the map, for the target it was computed at.
    target_at: Option<(f32, [f32; 2])>,
    /// Where the rollout's frame was drawn in the last frame (screen points).
    frame_rect: Option<egui::Rect>,
}

impl Default for ReturnsPanel {
    fn default() -> Self {
        Self {
            game: 0,
            target: 1.0,
            no_instruction: false,
            seed: 0,
            greedy: false,
            rollouts: 4,
            max_steps: 0,
            results_path: String::new(),
            source: None,
            map: None,
            map_job: None,
            shown: None,
            play_job: None,
            cursor: 0,
            playing: false,
            last_advance: 0.0,
            picture: CachedTexture::default(),
            generation: 0,
            results: Vec::new(),
            results_lines: Vec::new(),
            eval_job: None,
            error: None,
            repaint: None,
            opened: false,
            run: None,
            data: None,
            target_at: None,
            frame_rect: None,
        }
    }
}

impl ReturnsPanel {
    /// The map, once computed.
    pub fn map(&self) -> Option<&ReturnMap> {
        self.map.as_deref()
    }

    /// The last rollout played.
    pub fn shown(&self) -> Option<&Shown> {
        self.shown.as_ref()
    }

    /// The step shown.
    pub fn cursor(&self) -> usize {
        self.cursor
    }

    /// The evaluation plotted.
    pub fn results(&self) -> &[ReturnColumn] {
        &self.results
    }

    /// The panel's error, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Where the rollout's frame was drawn in the last frame (screen points).
    pub fn frame_rect(&self) -> Option<egui::Rect> {
        self.frame_rect
    }

    /// The active checkpoint or the Atari dataset changed: map again.
    pub fn refresh(&mut self, shared: &Shared, repaint: Option<egui::Context>) {
        self.repaint = repaint;
        let same = |a: Option<&Arc<Checkpoint>>, b: Option<&Arc<Checkpoint>>| match (a, b) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (a, b) => a.is_none() && b.is_none(),
        };
        let same_data = match (&self.data, &shared.atari) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (a, b) => a.is_none() && b.is_none(),
        };
        if self.opened && same_data && same(self.run.as_ref(), shared.atari_checkpoint()) {
            return; // a tabletop run or dataset changed: nothing here depends on it
        }
        (self.opened, self.run) = (true, shared.atari_checkpoint().cloned());
        self.data = shared.atari.clone();
        self.error = None;
        self.source = match source(shared) {
            Ok(s) => s,
            Err(e) => {
                self.error = Some(format!("{e:#}"));
                None
            }
        };
        self.map = None;
        self.shown = None;
        self.set_results(Vec::new());
        self.target_at = None;
        self.map_job.take().inspect(Job::cancel);
        self.play_job.take().inspect(Job::cancel);
        self.eval_job.take().inspect(Job::cancel);
        let Some(s) = self.source.clone() else { return };
        self.game = self.game.min(s.games.len().saturating_sub(1));
        if let Some(data) = s.data.clone() {
            let (agent, held) = (s.checkpoint.agent.clone(), s.checkpoint.held_out.clone());
            self.map_job = Some(Job::spawn("return map", self.repaint.clone(), move |w| {
                build_map(&agent, held.as_deref(), &data, w)
            }));
        }
    }

    /// Shows rollout step `t` (clamped to the rollout).
    pub fn seek(&mut self, t: usize) {
        let len = self.shown.as_ref().map_or(1, Shown::observations).max(1);
        self.cursor = t.min(len - 1);
    }

    /// Plays a rollout of the chosen game under the chosen instruction.
    pub fn play(&mut self) {
        let Some(s) = self.source.clone() else { return };
        let (z, told) = self.instruction(&s);
        let how = self.how(&s);
        self.error = None;
        self.playing = false;
        self.play_job = Some(Job::spawn("rollout", self.repaint.clone(), move |w| {
            w.stage("playing", how.max_steps);
            play(&s, how, z, told, w)
        }));
    }

    /// Evaluates the chosen game at targets -1, 0 and 1, and with no instruction.
    pub fn evaluate(&mut self) {
        let Some(s) = self.source.clone() else { return };
        let (how, rollouts) = (self.how(&s), self.rollouts.max(1));
        self.error = None;
        self.eval_job = Some(Job::spawn("evaluation", self.repaint.clone(), move |w| {
            evaluate(&s, how, rollouts, w)
        }));
    }

    /// Reads a `groot eval --json` file of an Atari run into the plot.
    pub fn load_results(&mut self, path: &Path) {
        match read_results(path) {
            Ok(r) => {
                self.set_results(r);
                self.error = None;
            }
            Err(e) => self.error = Some(format!("{e:#}")),
        }
    }

    /// Plots `results`, with their Spearman lines.
    fn set_results(&mut self, results: Vec<ReturnColumn>) {
        self.results_lines = spearman_lines(&results);
        self.results = results;
    }

    /// How the panel's rollouts are played now.
    fn how(&self, s: &Source) -> How {
        How {
            game: s.games[self.game].game,
            seed: self.seed,
            greedy: self.greedy,
            max_steps: match self.max_steps {
                0 => s.games[self.game].episode_cap(s.max_steps),
                n => n,
            },
        }
    }

    /// The z (None: the prior) and words of the next rollout.
    fn instruction(&self, s: &Source) -> (Option<Vec<f32>>, String) {
        if self.no_instruction {
            return (None, "no instruction (the prior)".into());
        }
        let z = s.checkpoint.agent.encode_return(self.target).mu;
        (Some(z), format!("return r = {:+.2}", self.target))
    }

    /// Draws the panel.
    pub fn show(&mut self, ui: &mut egui::Ui, shared: &Shared) {
        self.poll();
        if let Some(e) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
        let Some(s) = self.source.clone() else {
            let text = no_run_text(shared);
            if !text.is_empty() {
                ui.label(text);
            }
            return;
        };
        super::stepper_keyboard(ui, self);
        self.advance(ui);
        self.controls(ui, &s);
        // progress_ui is true when its Cancel was clicked: the job is dropped.
        if self.map_job.as_ref().is_some_and(|j| progress_ui(ui, j)) {
            self.map_job = None;
        }
        if self.play_job.as_ref().is_some_and(|j| progress_ui(ui, j)) {
            self.play_job = None;
        }
        if self.eval_job.as_ref().is_some_and(|j| progress_ui(ui, j)) {
            self.eval_job = None;
        }
        ui.separator();
        let side = ((ui.available_width() - 20.0) / 3.0).clamp(220.0, 420.0);
        ui.horizontal_top(|ui| {
            ui.vertical(|ui| {
                ui.set_width(side);
                self.map_view(ui, &s, side);
            });
            ui.vertical(|ui| {
                ui.set_width(side);
                self.rollout_view(ui);
            });
            ui.vertical(|ui| {
                ui.set_width(side);
                self.plot_view(ui, side);
            });
        });
    }

    fn controls(&mut self, ui: &mut egui::Ui, s: &Source) {
        ui.horizontal_wrapped(|ui| {
            let name = ui.label("game").id;
            egui::ComboBox::from_id_salt("return game")
                .selected_text(s.games[self.game].game.name())
                .show_ui(ui, |ui| {
                    for (i, g) in s.games.iter().enumerate() {
                        ui.selectable_value(&mut self.game, i, g.game.name());
                    }
                })
                .response
                .labelled_by(name);
            ui.add_enabled(
                !self.no_instruction,
                egui::Slider::new(&mut self.target, -2.0..=2.0).text("target return r"),
            )
            .on_hover_text(
                "the normalised return (R - mean) / std the agent is told, through e(z | r)",
            );
            ui.checkbox(&mut self.no_instruction, "no instruction")
                .on_hover_text(
                    "act on the prior e(z | o_1): the baseline every target is compared with",
                );
            let name = ui.label("seed").id;
            ui.add(egui::DragValue::new(&mut self.seed))
                .labelled_by(name);
            ui.checkbox(&mut self.greedy, "greedy");
            let name = ui.label("steps at most").id;
            ui.add(egui::DragValue::new(&mut self.max_steps).range(0..=100_000))
                .labelled_by(name)
                .on_hover_text("0: the game's episode cap in the run's data");
            let can_play = cfg!(feature = "atari") && self.play_job.is_none();
            if ui
                .add_enabled(can_play, egui::Button::new("New rollout"))
                .on_hover_text("plays one episode in ALE told the target (or nothing)")
                .on_disabled_hover_text(disabled_reason())
                .clicked()
            {
                self.play();
            }
        });
    }

    /// Moves the shown step on at 15 steps/s while playing.
    fn advance(&mut self, ui: &egui::Ui) {
        if !self.playing {
            return;
        }
        let len = self.shown.as_ref().map_or(0, Shown::observations);
        let now = ui.input(|i| i.time);
        let period = 1.0 / 15.0;
        if now - self.last_advance >= period {
            self.last_advance = now;
            if self.cursor + 1 < len {
                self.cursor += 1;
            } else {
                self.playing = false;
            }
        }
        ui.ctx()
            .request_repaint_after(std::time::Duration::from_secs_f64(period));
    }
}

/// What the panel tells a user when it has no run to work from.
fn no_run_text(shared: &Shared) -> &'static str {
    if shared.atari_checkpoint().is_some() {
        "" // the active run is an Atari one that could not be read: its error says why
    } else if shared.checkpoints.iter().any(|c| c.atari) {
        "Pick an Atari run in the checkpoint menu above."
    } else {
        "Open an Atari run (trained with `groot train --config atari` on `groot gen atari` data) and its dataset: this panel maps its reference episodes by return and plays it at the return you ask for."
    }
}

fn disabled_reason() -> &'static str {
    "this build has no ALE: build with `--features atari` to play (ALE is GPL-2.0, see README)"
}

/// The panel's source: the active Atari run, its games (from games.json, else from its
/// dataset) and the open Atari dataset.
fn source(shared: &Shared) -> anyhow::Result<Option<Source>> {
    let Some(c) = shared.atari_checkpoint() else {
        return Ok(None);
    };
    let data = shared.atari.clone();
    let (games, max_steps) = match (&c.games, &data) {
        (Some(g), _) => (g.games.clone(), g.max_steps),
        (None, Some(d)) => (d.manifest().games.clone(), d.manifest().max_steps),
        (None, None) => anyhow::bail!(
            "{}: the run keeps no games.json; open its Atari dataset for the games' statistics",
            c.dir.display()
        ),
    };
    anyhow::ensure!(!games.is_empty(), "{}: no games", c.dir.display());
    Ok(Some(Source {
        checkpoint: c.clone(),
        games,
        max_steps,
        data,
    }))
}

#[cfg(feature = "atari")]
fn play(
    s: &Source,
    how: How,
    z: Option<Vec<f32>>,
    told: String,
    w: &Worker,
) -> anyhow::Result<Shown> {
    let game = how.game;
    let record = s.games.iter().find(|g| g.game == game);
    let record = record.ok_or_else(|| anyhow::anyhow!("no statistics for {}", game.name()))?;
    let eval = how.eval(Vec::new(), 1)?;
    let agent = &s.checkpoint.agent;
    let played = groot_core::eval::atari::play_one(agent, game, z, &eval, how.seed, || {
        w.abort_if_cancelled();
        w.tick();
    })?;
    Ok(Shown {
        game,
        told,
        normalised: record.normalise(played.episode_return),
        played,
    })
}

#[cfg(not(feature = "atari"))]
fn play(_: &Source, _: How, _: Option<Vec<f32>>, _: String, _: &Worker) -> anyhow::Result<Shown> {
    anyhow::bail!(disabled_reason())
}

#[cfg(feature = "atari")]
fn evaluate(
    s: &Source,
    how: How,
    rollouts: usize,
    w: &Worker,
) -> anyhow::Result<Vec<ReturnColumn>> {
    use groot_core::eval::atari::evaluate_returns;
    let eval = how.eval(vec![-1.0, 0.0, 1.0], rollouts)?;
    w.stage("rollouts", 4 * rollouts);
    let agent = &s.checkpoint.agent;
    // how.max_steps is this game's cap already, or the one the panel was given.
    let records = groot_core::data::atari::one_cap(&s.games);
    [ReturnInstruction::Return, ReturnInstruction::None]
        .into_iter()
        .map(|instruction| {
            let games = evaluate_returns(agent, &records, None, instruction, &eval, || {
                w.abort_if_cancelled();
                w.tick();
            })?;
            Ok(ReturnColumn { instruction, games })
        })
        .collect()
}

#[cfg(not(feature = "atari"))]
fn evaluate(_: &Source, _: How, _: usize, _: &Worker) -> anyhow::Result<Vec<ReturnColumn>> {
    anyhow::bail!(disabled_reason())
}

/// [`game_shape`]'s markers in words, for the key.
const SHAPE_NAMES: [&str; 6] = [
    "circles",
    "squares",
    "triangles up",
    "triangles down",
    "triangles left",
    "triangles right",
];

fn same_dir(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}

impl Panel for ReturnsPanel {
    /// Whether the map, a rollout or an evaluation is being computed.
    fn busy(&self) -> bool {
        self.map_job.is_some() || self.play_job.is_some() || self.eval_job.is_some()
    }
    /// Takes what worker threads finished.
    fn poll(&mut self) {
        if let Some(job) = &mut self.map_job
            && let Some(result) = job.poll()
        {
            self.map_job = None;
            match result {
                Ok(m) => self.map = Some(Arc::new(m)),
                Err(e) => self.error = Some(format!("return map: {e:#}")),
            }
        }
        if let Some(job) = &mut self.play_job
            && let Some(result) = job.poll()
        {
            self.play_job = None;
            match result {
                Ok(s) => {
                    self.shown = Some(s);
                    self.generation += 1;
                    self.cursor = 0;
                }
                Err(e) => self.error = Some(format!("rollout: {e:#}")),
            }
        }
        if let Some(job) = &mut self.eval_job
            && let Some(result) = job.poll()
        {
            self.eval_job = None;
            match result {
                Ok(r) => self.set_results(r),
                Err(e) => self.error = Some(format!("evaluation: {e:#}")),
            }
        }
    }
}

impl Stepper for ReturnsPanel {
    /// Plays or pauses the frames; playing from the last frame starts again at the first.
    fn toggle_play(&mut self) {
        self.playing = !self.playing;
        let len = self.shown.as_ref().map_or(0, Shown::observations);
        if self.playing && self.cursor + 1 >= len {
            self.cursor = 0;
        }
    }

    fn step_by_one(&mut self, forward: bool) {
        self.playing = false;
        match forward {
            true => self.seek(self.cursor + 1),
            false => self.seek(self.cursor.saturating_sub(1)),
        }
    }
}
