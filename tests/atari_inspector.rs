//! The inspector's return panel on an Atari run (feature `atari`): reference episodes mapped
//! by return, a rollout told a return and stepped, an evaluation plotted, a results file read;
//! the tabletop panels leave the Atari run alone; `groot spectrum` scores the same run per
//! game; `groot data info` prints each game's skill imitator.
#![cfg(feature = "atari")]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use burn::tensor::Device;
use egui_kittest::Harness;
use groot::inspector::{Inspector, Tab, headless};
use groot_core::data::atari::AtariDataset;
use groot_core::data::atari::generate::{AtariGenConfig, generate};
use groot_core::env::atari::{Game, RomDir};
use groot_core::eval::returns::skill_imitator;
use groot_core::model::Config;
use groot_core::run::HeldOut;
use groot_core::train::{TrainOptions, train};

mod common;
use common::harness;

/// Twenty short Breakout and Pong episodes and a run trained on them for 20 steps, which
/// holds out 4 (a fifth).
fn fixture() -> &'static (tempfile::TempDir, PathBuf, PathBuf) {
    static FIXTURE: OnceLock<(tempfile::TempDir, PathBuf, PathBuf)> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let (data, run) = (tmp.path().join("atari"), tmp.path().join("run"));
        let mut gen_config = AtariGenConfig::new(
            vec![Game::Breakout, Game::Pong],
            20,
            RomDir::fetched(&[Game::Breakout, Game::Pong]).unwrap(),
        );
        gen_config.env.max_steps = 40;
        gen_config.seed = 5;
        generate(&gen_config, &data, false, &|| {}).unwrap();
        let mut config = Config::parse(include_str!("../assets/configs/atari.toml")).unwrap();
        let m = &mut config.model;
        (m.d_model, m.heads, m.stem_width, m.z_dim) = (32, 2, 4, 8);
        (m.encoder_layers, m.decoder_layers) = (1, 1);
        let t = &mut config.train;
        (t.batch, t.warmup, t.beta_warmup, t.val_every) = (8, 5, 5, 10);
        (t.checkpoint_every, t.val_episodes, t.decay_steps) = (10, 4, 0);
        let options = TrainOptions {
            data: data.clone(),
            config: Some(config),
            out: run.clone(),
            steps: 20,
            resume: false,
            init: None,
            device: Device::flex(),
        };
        train(&options, |_| {}).unwrap();
        (tmp, run, data)
    })
}

fn opened() -> Harness<'static, Inspector> {
    let (_, run, data) = fixture();
    harness(&[run.clone(), data.clone()])
}

#[test]
fn an_atari_run_opens_on_the_return_panel_with_its_held_out_episodes_mapped() {
    let (_, run, data) = fixture();
    let h = opened();
    let app = h.state();
    assert!(app.errors().is_empty(), "{:?}", app.errors());
    assert_eq!(app.tab, Tab::Returns);
    assert!(
        app.shared.checkpoint().is_none(),
        "the tabletop panels do not act with an Atari run"
    );
    let map = app
        .returns
        .map()
        .unwrap_or_else(|| panic!("no map: {:?}", app.returns.error()));
    let held = HeldOut::read(run).unwrap().unwrap().validation;
    let mapped: Vec<usize> = map.points.iter().map(|p| p.episode).collect();
    assert_eq!(mapped, held, "the run's held-out episodes, in order");
    assert_eq!(map.which, "held-out episodes");
    let dataset = AtariDataset::open(data).unwrap();
    for p in &map.points {
        let e = &dataset.manifest().episodes[p.episode];
        assert_eq!(p.game, e.game);
        assert!((p.level - e.normalised_return).abs() < 1e-5);
    }
    assert_eq!(map.xy.len(), map.points.len());
    assert_eq!(map.ladder.len(), 9, "e(z | r) for r = -2 ... 2");
    assert!(
        map.ladder
            .iter()
            .all(|(_, xy)| xy.iter().all(|v| v.is_finite()))
    );
}

#[test]
fn the_slider_s_return_instructs_a_rollout_that_steps_frame_by_frame() {
    let (_, _, data) = fixture();
    let mut h = opened();
    let panel = &mut h.state_mut().returns;
    panel.target = -1.0;
    panel.seed = 3;
    panel.max_steps = 30;
    panel.play();
    headless::settle(&mut h).unwrap();
    let panel = &h.state().returns;
    assert_eq!(panel.error(), None);
    let shown = panel.shown().expect("a rollout");
    assert_eq!(shown.told, "return r = -1.00");
    let p = &shown.played;
    assert_eq!(p.observations.len(), p.actions.len() + 1);
    assert!(p.actions.len() <= 30);
    let record = AtariDataset::open(data).unwrap();
    let record = record.manifest().game(shown.game).unwrap().clone();
    assert!((shown.normalised - record.normalise(p.episode_return)).abs() < 1e-12);
    h.key_press(egui::Key::ArrowRight);
    h.key_press(egui::Key::ArrowRight);
    h.run_steps(2);
    assert_eq!(h.state().returns.cursor(), 2, "→ steps the rollout");
    h.key_press(egui::Key::ArrowLeft);
    h.run_steps(2);
    assert_eq!(h.state().returns.cursor(), 1, "← steps back");
    // The prior instead of the target: the baseline, from the same seed.
    let panel = &mut h.state_mut().returns;
    panel.no_instruction = true;
    panel.play();
    headless::settle(&mut h).unwrap();
    let shown = h.state().returns.shown().unwrap();
    assert_eq!(shown.told, "no instruction (the prior)");
    // A tabletop dataset opened beside it changes nothing here.
    h.state_mut()
        .open_path(groot::inspector::demo_paths()[1].clone());
    headless::settle(&mut h).unwrap();
    assert!(h.state().shared.data.is_some());
    let shown = h.state().returns.shown().expect("the rollout stays");
    assert_eq!(shown.told, "no instruction (the prior)");
}

#[test]
fn an_evaluation_from_the_panel_is_plotted_and_a_results_file_is_read() {
    let mut h = opened();
    let panel = &mut h.state_mut().returns;
    (panel.rollouts, panel.max_steps) = (2, 20);
    panel.evaluate();
    headless::settle(&mut h).unwrap();
    let panel = &h.state().returns;
    assert_eq!(panel.error(), None);
    let results = panel.results().to_vec();
    assert_eq!(results.len(), 2, "return and no instruction");
    let targets: Vec<Option<f64>> = results[0].games[0]
        .targets
        .iter()
        .map(|t| t.target)
        .collect();
    assert_eq!(targets, vec![Some(-1.0), Some(0.0), Some(1.0)]);
    assert!(
        results[0].games[0]
            .targets
            .iter()
            .all(|t| t.returns.len() == 2)
    );
    assert_eq!(results[1].games[0].targets[0].target, None);
    let lines = groot::inspector::returns::spearman_lines(&results);
    assert_eq!(lines.len(), 2);
    assert!(
        lines[0].starts_with("breakout · return: -1: "),
        "{}",
        lines[0]
    );
    // What `groot eval --json` prints reads back into the plot.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("returns.json");
    std::fs::write(&file, serde_json::to_string(&results[..1]).unwrap()).unwrap();
    let panel = &mut h.state_mut().returns;
    panel.load_results(&file);
    assert_eq!(panel.results(), &results[..1]);
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"not\": 1}").unwrap();
    panel.load_results(&bad);
    let e = panel.error().unwrap();
    assert!(
        e.contains("bad.json") && e.contains("groot eval --json"),
        "{e}"
    );
    assert_eq!(panel.results(), &results[..1], "a bad file keeps the plot");
}

#[test]
fn the_return_panel_renders_an_atari_run_with_its_frame() {
    let (_, run, data) = fixture();
    let mut h = headless::harness(&[run.clone(), data.clone()]);
    headless::settle(&mut h).unwrap();
    headless::stage(&mut h, Tab::Returns).unwrap();
    let panel = &h.state().returns;
    let steps = panel
        .shown()
        .expect("stage plays a rollout")
        .played
        .actions
        .len();
    assert_eq!(panel.cursor(), 40.min(steps));
    let observation = panel.shown().unwrap().played.observations[panel.cursor()].clone();
    let rect = panel.frame_rect().expect("the frame is drawn");
    assert_eq!(rect.size(), egui::vec2(336.0, 336.0), "84 x 84 drawn 4x");
    let image = h.render().unwrap();
    assert_eq!(image.dimensions(), (1440, 900));
    // The centre of each 4 x 4 block is the observation's pixel, within texture filtering.
    let (left, top) = (rect.min.x as u32, rect.min.y as u32);
    let mut off = 0;
    for y in 0..84 {
        for x in 0..84 {
            let p = image.get_pixel(left + 4 * x + 2, top + 4 * y + 2);
            let want = observation[(y * 84 + x) as usize];
            if (0..3).any(|c| p[c].abs_diff(want) > 2) {
                off += 1;
            }
        }
    }
    assert!(
        off <= 84 * 84 / 100,
        "{off} of 7,056 pixels differ from the observation"
    );
    if let Some(dir) = std::env::var_os("GROOT_SCREENSHOT_DIR") {
        image
            .save(Path::new(&dir).join("returns-atari.png"))
            .unwrap();
    }
}

#[test]
fn spectrum_scores_an_atari_run_per_game_against_its_actions_frequencies() {
    let (_, run, data) = fixture();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_groot"))
        .args(["spectrum", "--ckpt"])
        .arg(run)
        .arg("--data")
        .arg(data)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("4 held-out episodes"), "{text}");
    let row = |name: &str| -> Vec<f32> {
        let line = text
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("{text}"));
        line.split_whitespace()
            .skip(1)
            .map(|v| v.parse().unwrap())
            .collect()
    };
    let held = HeldOut::read(run).unwrap().unwrap();
    let dataset = AtariDataset::open(data).unwrap();
    let games = |g: &str| {
        let of = |i: &&usize| dataset.manifest().episodes[**i].game.name() == g;
        held.validation.iter().filter(of).count()
    };
    for (game, actions) in [("breakout", 4f32), ("pong", 6f32)] {
        if games(game) == 0 {
            continue;
        }
        // count, posterior, prior, shuffled, return, shuffled, actions' frequencies, ...
        let cells = row(game);
        assert!(cells[0] > 0.0 && cells[1].is_finite(), "{game}: {cells:?}");
        assert!(
            cells[6] > 0.0 && cells[6] <= actions.ln() + 1e-3,
            "{game}: {cells:?}"
        );
    }
    let all = row("all");
    assert!(all[6] > 0.0, "the pooled frequencies: {all:?}");
}

#[test]
fn data_info_gives_each_games_skill_imitator_as_the_library_computes_it() {
    let (_, _, data) = fixture();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_groot"))
        .args(["data", "info", "--json"])
        .arg(data)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let games: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
    let dataset = AtariDataset::open(data).unwrap();
    assert_eq!(games.len(), 2);
    for row in games {
        let name = row["game"].as_str().unwrap();
        let episodes: Vec<(f64, f64)> = dataset
            .manifest()
            .episodes
            .iter()
            .filter(|e| e.game.name() == name)
            .map(|e| (e.skill as f64, e.normalised_return))
            .collect();
        let own = skill_imitator(&episodes, &[-1.0, 0.0, 1.0], 20, 500, 0).unwrap();
        let printed = row["skill_imitator_spearman"].as_f64().unwrap();
        assert!(
            (printed - own).abs() < 1e-12,
            "{name}: {printed} against {own}"
        );
    }
}
