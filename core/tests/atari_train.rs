//! Training on Atari data and the return evaluation (feature `atari`): batches carry ALE's
//! action numbers, the episodes' normalised returns and stacked frames; a run trains and
//! validates on held-out episodes; rollouts under return, video and no instructions are
//! deterministic from their seed and normalised by the dataset's statistics.
#![cfg(feature = "atari")]

use burn::tensor::Device;
use groot_core::data::atari::generate::{AtariGenConfig, generate};
use groot_core::data::atari::{AtariDataset, FRAME_BYTES, GameRecord, one_cap};
use groot_core::env::atari::preprocess::Resizer;
use groot_core::env::atari::{Game, OBSERVATION_SIDE, RomDir};
use groot_core::eval::atari::{ReturnEval, evaluate_returns, play_one, play_watched, rollout_seed};
use groot_core::eval::returns::{References, ReturnInstruction};
use groot_core::model::backbone::patchify;
use groot_core::model::{Agent, Config, Labels};
use groot_core::run::HeldOut;
use groot_core::train::{AtariCorpus, Demonstrations, Segment, TrainOptions, train};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn rom_dir() -> RomDir {
    static DIR: OnceLock<RomDir> = OnceLock::new();
    DIR.get_or_init(|| RomDir::fetched(&[Game::Breakout, Game::Pong]).unwrap())
        .clone()
}

/// Ten short Breakout and Pong episodes, generated once per test binary.
fn dataset() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, path) = DIR.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("atari");
        let mut config = AtariGenConfig::new(vec![Game::Breakout, Game::Pong], 10, rom_dir());
        config.env.max_steps = 40;
        config.episodes_per_shard = 5;
        config.seed = 9;
        generate(&config, &out, false, &|| {}).unwrap();
        (tmp, out)
    });
    path
}

/// The bundled Atari config, shrunk to train in seconds.
fn tiny() -> Config {
    let mut config = Config::parse(include_str!("../../assets/configs/atari.toml")).unwrap();
    let m = &mut config.model;
    (m.d_model, m.heads, m.stem_width, m.z_dim) = (32, 2, 4, 8);
    (m.encoder_layers, m.decoder_layers) = (1, 1);
    let t = &mut config.train;
    (
        t.batch,
        t.warmup,
        t.beta_warmup,
        t.val_every,
        t.checkpoint_every,
    ) = (8, 5, 5, 10, 10);
    t.val_episodes = 2;
    t.decay_steps = 0;
    config
}

#[test]
fn atari_batches_carry_ale_actions_normalised_returns_and_stacked_frames() {
    let dataset = AtariDataset::open(dataset()).unwrap();
    let config = tiny();
    let all: Vec<usize> = (0..dataset.len()).collect();
    let corpus = AtariCorpus::load_episodes(&dataset, &config.model, &all).unwrap();
    let pong = (0..dataset.len())
        .find(|&i| corpus.game(i) == Game::Pong)
        .unwrap();
    let episode = dataset.episode(pong).unwrap();
    let record = dataset.manifest().game(Game::Pong).unwrap();
    let segments = vec![Segment {
        episode: pong,
        start: 5,
        len: 8,
        mirror: false,
    }];
    let device = Device::flex();
    let eps = vec![0.0; config.model.z_dim];
    let batch = corpus.batch(segments, 1, &eps, 8, &config.model, &device);
    let actions: Vec<i64> = batch.actions.clone().try_into_vec_as::<i64>().unwrap();
    let expected: Vec<i64> = (5..13)
        .map(|t| record.actions[episode.action(t)] as i64)
        .collect();
    assert_eq!(
        actions, expected,
        "ALE's numbers of the minimal set's actions"
    );
    let Some(Labels::Return(returns)) = &batch.labels else {
        panic!("a labeled Atari segment carries its return")
    };
    let returns: Vec<f32> = returns.clone().into_data().try_to_vec().unwrap();
    assert_eq!(returns, vec![episode.record.normalised_return as f32]);
    // The first policy frame holds observations 3, 4 and 5, resized, in its channels.
    let side = config.model.image_size;
    let resizer = Resizer::new(84, 84, side, side);
    let resized = |t: usize| resizer.resize(&episode.gray(t).unwrap());
    let frame = corpus.frame(pong, 5);
    for (c, t) in [3, 4, 5].into_iter().enumerate() {
        let channel: Vec<u8> = frame.rgb.iter().skip(c).step_by(3).copied().collect();
        assert_eq!(channel, resized(t), "channel {c} is observation {t}");
    }
    let patches: Vec<f32> = batch.patches.clone().into_data().try_to_vec().unwrap();
    let want = patchify(&[&frame.rgb], side, config.model.input_patch());
    assert_eq!(&patches[..want.len()], want.as_slice());
    assert_eq!(FRAME_BYTES, (OBSERVATION_SIDE * OBSERVATION_SIDE) as usize);
}

#[test]
fn a_tabletop_config_is_refused_by_name() {
    let dataset = AtariDataset::open(dataset()).unwrap();
    let tabletop = Config::parse(include_str!("../../assets/configs/cpu.toml")).unwrap();
    let error = match AtariCorpus::load_episodes(&dataset, &tabletop.model, &[0]) {
        Ok(_) => panic!("a two-axis model loaded Atari data"),
        Err(e) => format!("{e:#}"),
    };
    assert!(
        error.contains("Atari actions need action_axes = 1"),
        "{error}"
    );
}

/// Sampled rollouts of one game: `rollouts` per target, at most `max_steps` each.
fn rollouts_of(
    game: Game,
    targets: Vec<f64>,
    rollouts: usize,
    max_steps: usize,
    seed: u64,
) -> ReturnEval {
    ReturnEval {
        roms: rom_dir(),
        games: vec![game],
        targets,
        rollouts,
        max_steps,
        seed,
        greedy: false,
    }
}

fn trained_run() -> &'static Path {
    static RUN: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, path) = RUN.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("run");
        let options = TrainOptions {
            data: dataset().to_path_buf(),
            config: Some(tiny()),
            out: out.clone(),
            steps: 40,
            resume: false,
            init: None,
            device: Device::flex(),
        };
        train(&options, |_| {}).unwrap();
        (tmp, out)
    });
    path
}

#[test]
fn a_run_on_atari_data_learns_and_validates_on_held_out_episodes() {
    let run = trained_run();
    let metrics = groot_core::train::run::read_metrics(run).unwrap();
    assert_eq!(metrics.len(), 40);
    let mean = |m: &[groot_core::train::StepMetrics]| {
        m.iter().map(|s| s.bc_per_step).sum::<f32>() / m.len() as f32
    };
    let (first, last) = (mean(&metrics[..5]), mean(&metrics[35..]));
    assert!(last < first, "BC per action {first} -> {last}");
    assert!(
        metrics
            .iter()
            .all(|m| m.align_nll.is_some() == (m.labeled > 0))
    );
    let held = HeldOut::read(run).unwrap().unwrap();
    assert_eq!(held.validation.len(), 2);
    let tokenizer = groot_core::run::Run::open(run).unwrap().tokenizer;
    assert_eq!(
        tokenizer.vocab_size(),
        5,
        "returns, not sentences: the special pieces only"
    );
    let lines = groot_core::train::read_validation(run);
    let validation: Vec<_> = lines.iter().filter(|l| l.split == "validation").collect();
    assert_eq!(validation.len(), 4, "every 10 steps");
    let last = &validation.last().unwrap().all;
    assert!(last.bc.is_finite() && last.bc_text.is_finite() && last.kl_text.is_finite());
}

#[test]
fn validation_scores_each_game_apart_against_its_actions_frequencies() {
    let lines = groot_core::train::read_validation(trained_run());
    let probe = lines.iter().rfind(|l| l.split == "training").unwrap();
    let games: Vec<&str> = probe.groups.keys().map(String::as_str).collect();
    assert_eq!(games, ["breakout", "pong"]);
    let counted: usize = probe.groups.values().map(|g| g.segments).sum();
    assert_eq!(counted, probe.all.segments, "every segment in one game");
    // At most the entropy of a uniform choice among the game's minimal actions.
    for (game, most) in [("breakout", 4f32.ln()), ("pong", 6f32.ln())] {
        let frequencies = probe.groups[game].bc_frequencies.unwrap();
        assert!(
            frequencies > 0.0 && frequencies <= most + 1e-5,
            "{game}: {frequencies}"
        );
        assert!(probe.groups[game].bc.is_finite());
    }
    let pooled = probe.all.bc_frequencies.unwrap();
    let least = probe.groups.values().map(|g| g.bc_frequencies.unwrap());
    assert!(
        pooled >= least.fold(f32::INFINITY, f32::min),
        "pooled {pooled}"
    );
}

#[test]
fn return_rollouts_are_seeded_and_normalised_by_the_dataset() {
    let run = trained_run();
    let agent = Agent::load(run).unwrap();
    let dataset = AtariDataset::open(dataset()).unwrap();
    let held = HeldOut::read(run).unwrap().unwrap();
    let eval = rollouts_of(Game::Pong, vec![-1.0, 1.0], 2, 30, 4);
    let all: Vec<usize> = (0..dataset.len()).collect();
    for instruction in [ReturnInstruction::Return, ReturnInstruction::Video] {
        let games = &dataset.manifest().games;
        let refs = Some((&dataset, all.as_slice()));
        let one = evaluate_returns(&agent, games, refs, instruction, &eval, || {}).unwrap();
        let two = evaluate_returns(&agent, games, refs, instruction, &eval, || {}).unwrap();
        assert_eq!(one, two, "{instruction:?}: rollouts follow their seed");
        let record = dataset.manifest().game(Game::Pong).unwrap();
        assert_eq!(one[0].targets.len(), 2);
        for t in &one[0].targets {
            assert_eq!(t.returns.len(), 2);
            for (r, n) in t.returns.iter().zip(&t.normalised) {
                assert!((record.normalise(*r) - n).abs() < 1e-12);
            }
        }
        let followed = if instruction == ReturnInstruction::Video {
            2
        } else {
            0
        };
        for t in &one[0].targets {
            assert_eq!(t.references.len(), followed);
            assert_eq!(t.reference_episodes.len(), followed);
            for (&level, &i) in t.references.iter().zip(&t.reference_episodes) {
                let episode = &dataset.manifest().episodes[i];
                assert_eq!(episode.game, Game::Pong, "episode {i} is a Pong reference");
                let own = record.normalise(episode.episode_return);
                assert!((own - level).abs() < 1e-12, "episode {i} has its own level");
            }
        }
    }
    // The run keeps its games' statistics: no instruction needs no dataset.
    let kept = groot_core::train::atari::read_games(run).unwrap().unwrap();
    assert_eq!(
        (kept.max_steps, &kept.games),
        (40, &dataset.manifest().games)
    );
    let games = kept.games;
    let none = ReturnInstruction::None;
    let played = evaluate_returns(&agent, &games, None, none, &eval, || {}).unwrap();
    assert_eq!(played[0].targets.len(), 1, "one row: no target to vary");
    assert_eq!(played[0].targets[0].target, None);
    let video = ReturnInstruction::Video;
    let e = evaluate_returns(&agent, &games, None, video, &eval, || {}).unwrap_err();
    assert!(e.to_string().contains("need the dataset"), "{e}");
    let held = &held.validation;
    let refs = Some((&dataset, held.as_slice()));
    evaluate_returns(&agent, &games, refs, ReturnInstruction::None, &eval, || {}).unwrap();
    assert_eq!(played[0].spearman, None, "no target, no correlation");
}

#[test]
fn a_games_own_cap_bounds_its_rollouts_unless_one_cap_serves_all() {
    let agent = Agent::load(trained_run()).unwrap();
    let mut games = AtariDataset::open(dataset())
        .unwrap()
        .manifest()
        .games
        .clone();
    games.iter_mut().for_each(|g| g.max_steps = Some(12));
    let eval = rollouts_of(Game::Pong, vec![0.0], 2, 30, 4);
    let lengths = |games: &[GameRecord]| {
        let instruction = ReturnInstruction::Return;
        let played = evaluate_returns(&agent, games, None, instruction, &eval, || {});
        played.unwrap()[0].targets[0].lengths.clone()
    };
    assert_eq!(lengths(&games), [12, 12], "Pong's own cap");
    assert_eq!(
        lengths(&one_cap(&games)),
        [30, 30],
        "no game of Pong ends in 30 steps"
    );
}

#[test]
fn an_exported_atari_run_keeps_its_games_and_plays_without_the_dataset() {
    let run = trained_run();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("half");
    let opened = groot_core::run::Run::open(run).unwrap();
    groot_core::run::export(&opened, &out, true).unwrap();
    let read = groot_core::train::atari::read_games;
    let kept = read(&out).unwrap().expect("the export keeps games.json");
    assert_eq!(Some(&kept), read(run).unwrap().as_ref());
    let eval = rollouts_of(Game::Breakout, vec![1.0], 1, 10, 1);
    let agent = Agent::load(&out).unwrap();
    let r = ReturnInstruction::Return;
    let played = evaluate_returns(&agent, &kept.games, None, r, &eval, || {}).unwrap();
    assert_eq!(played[0].targets[0].returns.len(), 1);
}

#[test]
fn one_rollout_replays_the_evaluation_and_records_every_step() {
    let run = trained_run();
    let agent = Agent::load(run).unwrap();
    let dataset = AtariDataset::open(dataset()).unwrap();
    // Pong scores a point against a poor player within a few hundred steps: the returns
    // compared are not the zero any unscored episode has.
    let eval = rollouts_of(Game::Pong, vec![0.5], 3, 300, 11);
    let games = &dataset.manifest().games;
    let instruction = ReturnInstruction::Return;
    let evaluated = evaluate_returns(&agent, games, None, instruction, &eval, || {}).unwrap();
    let z = agent.encode_return(0.5).mu;
    let mut steps = 0;
    let alone: Vec<_> = (0..3)
        .map(|k| {
            let seed = rollout_seed(eval.seed, k);
            play_one(&agent, Game::Pong, Some(z.clone()), &eval, seed, || {
                steps += 1
            })
            .unwrap()
        })
        .collect();
    let returns: Vec<f64> = alone.iter().map(|p| p.episode_return).collect();
    assert_eq!(
        returns, evaluated[0].targets[0].returns,
        "each rollout alone plays as it did in the evaluation's batch of three"
    );
    assert!(returns.iter().all(|&r| r != 0.0), "{returns:?}");
    let lengths: Vec<usize> = alone.iter().map(|p| p.actions.len()).collect();
    assert_eq!(
        lengths, evaluated[0].targets[0].lengths,
        "steps each rollout lasted"
    );
    let played = &alone[0];
    let total: f64 = played.rewards.iter().map(|&r| r as f64).sum();
    assert_eq!(played.episode_return, total);
    assert_eq!(steps, alone.iter().map(|p| p.actions.len()).sum::<usize>());
    assert_eq!(played.actions.len(), 300, "the cap ends the episode");
    assert_eq!(played.observations.len(), played.actions.len() + 1);
    assert!(played.observations.iter().all(|o| o.len() == FRAME_BYTES));
    let allowed = &dataset.manifest().game(Game::Pong).unwrap().actions;
    assert!(played.actions.iter().all(|a| allowed.contains(a)));
    let seed = rollout_seed(eval.seed, 0);
    let (none, again) = (
        play_one(&agent, Game::Pong, None, &eval, seed, || {}).unwrap(),
        play_one(&agent, Game::Pong, None, &eval, seed, || {}).unwrap(),
    );
    assert_eq!(
        none.actions, again.actions,
        "the prior's rollout follows its seed"
    );
    let episodes = [0, 3, 7];
    let refs = References::embed(&agent, &dataset, &episodes, || {}).unwrap();
    assert_eq!(refs.latents.len(), 3);
    for (k, &i) in episodes.iter().enumerate() {
        let e = &dataset.manifest().episodes[i];
        assert_eq!(refs.games[k], e.game);
        let record = dataset.manifest().game(e.game).unwrap();
        assert!((refs.levels[k] - record.normalise(e.episode_return)).abs() < 1e-5);
    }
}

#[test]
fn a_watcher_sees_every_step_before_it_is_taken_as_the_evaluation_plays_it() {
    let agent = Agent::load(trained_run()).unwrap();
    let eval = rollouts_of(Game::Pong, vec![0.5], 2, 120, 5);
    let z = agent.encode_return(0.5).mu;
    let seeds: Vec<u64> = (0..2).map(|k| rollout_seed(eval.seed, k)).collect();
    let mut seen: Vec<Vec<(Vec<u8>, i32)>> = vec![Vec::new(); 2];
    let ended = play_watched(
        &agent,
        Game::Pong,
        &eval,
        &seeds,
        |_, _| Ok(z.clone()),
        |w| {
            let minimal: Vec<usize> = w.env.ale_actions().iter().map(|&a| a as usize).collect();
            assert_eq!(w.allowed, &minimal[..]);
            let total: f32 = w.allowed.iter().map(|&a| w.policy.probs[0][a]).sum();
            assert!(total > 0.0 && w.policy.probs[0][w.action] > 0.0);
            seen[w.lane].push((w.env.observation().to_vec(), w.action as i32));
        },
    )
    .unwrap();
    for (k, &seed) in seeds.iter().enumerate() {
        let alone = play_one(&agent, Game::Pong, Some(z.clone()), &eval, seed, || {}).unwrap();
        let (observations, actions): (Vec<_>, Vec<_>) = seen[k].iter().cloned().unzip();
        assert_eq!(actions, alone.actions, "the watcher sees the action taken");
        assert_eq!(
            observations,
            alone.observations[..alone.actions.len()],
            "and the screen it was taken on"
        );
        assert_eq!(ended[k].steps, alone.actions.len());
        assert_eq!(ended[k].episode_return, alone.episode_return);
    }
}

#[test]
fn references_are_levelled_by_the_runs_normalisation_not_their_datasets() {
    let agent = Agent::load(trained_run()).unwrap();
    let dataset = AtariDataset::open(dataset()).unwrap();
    let own = dataset.manifest().game(Game::Pong).unwrap().clone();
    let all: Vec<usize> = (0..dataset.len()).collect();
    let refs = References::load(&agent, &dataset, &all, &own).unwrap();
    let pong = |i: &usize| dataset.manifest().episodes[*i].game == Game::Pong;
    assert_eq!(
        refs.episodes,
        all.iter().copied().filter(pong).collect::<Vec<_>>()
    );
    for (k, &i) in refs.episodes.iter().enumerate() {
        let e = &dataset.manifest().episodes[i];
        assert!((refs.levels[k] - e.normalised_return).abs() < 1e-5);
    }
    // A run whose data scored one standard deviation higher on average reads every
    // reference one lower.
    let higher = GameRecord {
        return_mean: own.return_mean + own.return_std,
        ..own.clone()
    };
    let shifted = References::load(&agent, &dataset, &all, &higher).unwrap();
    for (a, b) in refs.levels.iter().zip(&shifted.levels) {
        assert!((a - 1.0 - b).abs() < 1e-9, "{a} {b}");
    }
    assert_eq!(refs.latents, shifted.latents);
}
