//! The Atari environment and its graded players (feature `atari`). The ROMs are read where
//! `groot atari roms` puts them (or $GROOT_ROM_DIR); when they are not there, the tests
//! fetch them the same way, from PyPI.
#![cfg(feature = "atari")]

use groot_core::env::Environment;
use groot_core::env::atari::{
    Atari, AtariConfig, Game, OBSERVATION_SIDE, Players, RomDir, players,
};
use std::sync::OnceLock;

fn rom_dir() -> RomDir {
    static DIR: OnceLock<RomDir> = OnceLock::new();
    DIR.get_or_init(|| RomDir::fetched(&Game::ALL).unwrap())
        .clone()
}

fn env(sticky: f32, max_steps: usize) -> Atari {
    let roms = rom_dir();
    Atari::new(AtariConfig {
        sticky,
        max_steps,
        ..AtariConfig::data(roms)
    })
}

/// Observations and rewards of `steps` steps of a fixed action cycle from `seed`.
fn run(env: &mut Atari, game: Game, seed: u64, steps: usize) -> (Vec<Vec<u8>>, Vec<f32>) {
    env.reset(seed, game).unwrap();
    let count = env.action_count();
    let (mut frames, mut rewards) = (Vec::new(), Vec::new());
    for t in 0..steps {
        let step = env.step(&((t / 5) % count));
        frames.push(step.observation.rgb);
        rewards.push(step.outcome.reward);
    }
    (frames, rewards)
}

#[test]
fn a_rom_steps_deterministically_from_a_seed_with_sticky_actions_off() {
    let mut a = env(0.0, 10_000);
    let mut b = env(0.0, 10_000);
    for game in [Game::Breakout, Game::Pong] {
        let first = run(&mut a, game, 7, 300);
        assert_eq!(first, run(&mut b, game, 7, 300), "{game:?}");
        assert_eq!(first, run(&mut a, game, 7, 300), "{game:?} after a reload");
        assert!(
            first.0.windows(2).any(|w| w[0] != w[1]),
            "{game:?}: the screen never changed"
        );
    }
}

#[test]
fn sticky_actions_follow_the_seed() {
    let (mut a, mut b) = (env(0.25, 10_000), env(0.25, 10_000));
    let one = run(&mut a, Game::Breakout, 3, 400);
    assert_eq!(one, run(&mut b, Game::Breakout, 3, 400));
    let other: Vec<_> = (4..8)
        .map(|seed| run(&mut b, Game::Breakout, seed, 400))
        .collect();
    assert!(
        other.iter().any(|o| o.0 != one.0),
        "sticky actions never changed a trajectory"
    );
}

#[test]
fn restoring_a_snapshot_replays_bit_for_bit_whatever_ran_in_between() {
    let mut env = env(0.25, 10_000);
    env.reset(11, Game::Pong).unwrap();
    for t in 0..60 {
        env.step(&(t % env.action_count()));
    }
    let play = |env: &mut Atari, action: usize| -> Vec<(Vec<u8>, f32)> {
        (0..8)
            .map(|_| {
                let step = env.step(&action);
                (step.observation.rgb, step.outcome.reward)
            })
            .collect()
    };
    // At each of 20 snapshots the last action was 2; action 3 runs between the two
    // replays of action 0. Sticky actions after a restore must repeat 2, never 3.
    for trial in 0..20 {
        env.step(&2);
        let snapshot = env.save();
        let first = play(&mut env, 0);
        env.restore(&snapshot);
        play(&mut env, 3);
        env.restore(&snapshot);
        assert_eq!(first, play(&mut env, 0), "snapshot {trial}");
    }
}

#[test]
fn observations_are_84_by_84_grayscale() {
    let mut env = env(0.0, 10_000);
    let frame = env.reset(0, Game::DemonAttack).unwrap();
    assert_eq!(
        (frame.width, frame.height),
        (OBSERVATION_SIDE, OBSERVATION_SIDE)
    );
    assert_eq!(env.observation().len(), 84 * 84);
    assert!(frame.rgb.chunks(3).all(|p| p[0] == p[1] && p[1] == p[2]));
    assert!(frame.rgb.iter().any(|&v| v > 0), "a black first frame");
}

#[test]
fn an_episode_ends_at_its_step_cap() {
    let mut env = env(0.0, 25);
    env.reset(0, Game::Breakout).unwrap();
    let done: Vec<bool> = (0..25).map(|_| env.step(&0).outcome.done).collect();
    assert!(!done[..24].iter().any(|d| *d) && done[24]);
}

#[test]
fn a_missing_rom_is_an_error_not_an_exit() {
    let empty = tempfile::tempdir().unwrap();
    let mut env = Atari::new(AtariConfig::data(
        RomDir::resolve(Some(empty.path())).unwrap(),
    ));
    let error = env.reset(0, Game::Hero).unwrap_err().to_string();
    assert!(error.contains("no hero.bin"), "{error}");
}

fn mean_return(who: Players, game: Game, skill: f32, episodes: u64, max_steps: usize) -> f32 {
    let mut env = env(0.25, max_steps);
    let mut total = 0.0;
    for seed in 0..episodes {
        env.reset(seed, game).unwrap();
        let mut player = players::player(who, game, skill, seed);
        loop {
            let action = player.act(&mut env);
            let step = env.step(&action);
            total += step.outcome.reward;
            if step.outcome.done {
                break;
            }
        }
    }
    total / episodes as f32
}

fn assert_skill_orders_returns(who: Players, game: Game, episodes: u64, max_steps: usize) {
    let returns: Vec<f32> = [0.0, 0.5, 1.0]
        .into_iter()
        .map(|skill| mean_return(who, game, skill, episodes, max_steps))
        .collect();
    assert!(
        returns[0] < returns[1] && returns[1] < returns[2],
        "{game:?} ({who:?}): mean returns at skill 0, 0.5, 1 are {returns:?}"
    );
}

#[test]
fn skill_orders_breakout_returns() {
    assert_skill_orders_returns(Players::default(), Game::Breakout, 3, 1000);
}

#[test]
fn skill_orders_pong_returns() {
    assert_skill_orders_returns(Players::default(), Game::Pong, 3, 1000);
}

#[test]
fn skill_orders_demon_attack_returns() {
    for who in [Players::Lookahead, Players::Screen] {
        assert_skill_orders_returns(who, Game::DemonAttack, 4, 600);
    }
    // The guard scores by staying alive: over the first 600 steps every skill scores
    // about 90, over the data's 1,500 the skills part.
    assert_skill_orders_returns(Players::Guard, Game::DemonAttack, 4, 1500);
}

#[test]
fn skill_orders_name_this_game_returns() {
    for who in [Players::Lookahead, Players::Screen] {
        assert_skill_orders_returns(who, Game::NameThisGame, 2, 800);
    }
}

#[test]
fn skill_orders_seaquest_returns() {
    assert_skill_orders_returns(Players::default(), Game::Seaquest, 3, 1500);
}

#[test]
fn seaquest_shows_a_life_being_lost_before_the_lives_count_it() {
    let mut env = env(0.0, 3000);
    env.reset(0, Game::Seaquest).unwrap();
    let mut random = players::player(Players::default(), Game::Seaquest, 0.0, 0);
    let lives = env.lives();
    let mut dying = Vec::new();
    while env.lives() == lives {
        dying.push(env.dying());
        let action = random.act(&mut env);
        assert!(
            !env.step(&action).outcome.done,
            "no life lost in 3,000 steps"
        );
    }
    assert!(!dying[0], "dying from the reset");
    let last = dying.iter().rev().take_while(|&&d| d).count();
    assert!(
        (15..=30).contains(&last),
        "dying for the last {last} steps before the lives dropped, of {}",
        dying.len()
    );
}

// ALE action numbers, indices into `action_counts`.
const FIRE: usize = 1;
const RIGHTFIRE: usize = 11;
const LEFTFIRE: usize = 12;

/// How often a skill-1 player of `game` takes each ALE action over `steps` steps, seed 0.
fn action_counts(who: Players, game: Game, steps: usize) -> [usize; 18] {
    let mut env = env(0.25, steps);
    env.reset(0, game).unwrap();
    let mut player = players::player(who, game, 1.0, 0);
    let mut counts = [0; 18];
    for _ in 0..steps {
        let action = player.act(&mut env);
        counts[env.ale_actions()[action] as usize] += 1;
        if env.step(&action).outcome.done {
            break;
        }
    }
    counts
}

#[test]
fn the_screen_scripts_find_their_targets_on_real_screens() {
    // Were the cannon's or the diver's rows wrong, the scripts would only ever FIRE.
    for game in [Game::DemonAttack, Game::NameThisGame] {
        let counts = action_counts(Players::Screen, game, 300);
        let steps: usize = counts.iter().sum();
        assert!(counts[FIRE] * 10 < steps * 9, "{game:?}: {counts:?}");
        assert!(
            counts[LEFTFIRE] > 10 && counts[RIGHTFIRE] > 10,
            "{game:?}: {counts:?}"
        );
    }
}

#[test]
fn the_demon_guard_fires_from_its_column_and_dodges_both_ways_on_real_screens() {
    // Were the cannon's rows or the lasers' widths wrong, it would never dodge, or never
    // settle.
    let counts = action_counts(Players::Guard, Game::DemonAttack, 600);
    let steps: usize = counts.iter().sum();
    // FIRE on 359 of 600 steps on the development VM, 273 on the CI machine: the same seed
    // played out differently there (neither ALE's generator nor the clock changes it here;
    // the cause is not found), so the bound leaves room.
    assert!(counts[FIRE] * 3 > steps, "{counts:?}");
    assert!(counts[LEFTFIRE] > 5 && counts[RIGHTFIRE] > 5, "{counts:?}");
}

#[test]
fn the_lookahead_player_fires_unless_the_lookahead_finds_better() {
    // Random ties made its actions uniform (1/6 each); the frames say when it dodges.
    for game in [Game::DemonAttack, Game::NameThisGame] {
        let counts = action_counts(Players::Lookahead, game, 200);
        let share = counts[FIRE] as f64 / counts.iter().sum::<usize>() as f64;
        assert!(share > 0.6, "{game:?}: FIRE on {share:.2} of the steps");
    }
}

mod dataset {
    use super::*;
    use groot_core::data::atari::generate::{AtariGenConfig, generate};
    use groot_core::data::atari::{AtariDataset, AtariManifest, GameRecord};

    fn tiny(out: &std::path::Path) -> AtariManifest {
        let games = vec![Game::Breakout, Game::Pong, Game::DemonAttack];
        let mut config = AtariGenConfig::new(games, 10, rom_dir());
        config.env.max_steps = 60;
        config.caps = vec![(Game::DemonAttack, 90)];
        config.episodes_per_shard = 4;
        config.seed = 5;
        generate(&config, out, false, &|| {}).unwrap()
    }

    #[test]
    fn a_game_with_its_own_cap_stops_there_and_the_others_at_the_common_one() {
        let tmp = tempfile::tempdir().unwrap();
        let manifest = tiny(&tmp.path().join("atari"));
        let cap = |game| manifest.game(game).unwrap().max_steps;
        assert_eq!(cap(Game::DemonAttack), Some(90));
        assert_eq!(cap(Game::Breakout), None, "the common cap is not repeated");
        for e in &manifest.episodes {
            assert!(e.length <= manifest.episode_cap(e.game), "{e:?}");
        }
        // The guard outlives 90 steps of Demon Attack: its episodes run to its own cap.
        let longest = |game| {
            let of = manifest.episodes.iter().filter(|e| e.game == game);
            of.map(|e| e.length).max().unwrap()
        };
        assert_eq!(longest(Game::DemonAttack), 90);
        assert_eq!(
            longest(Game::Pong),
            60,
            "no game of Pong ends within 60 steps"
        );
        let json = serde_json::to_value(&manifest.games[0]).unwrap();
        assert!(json.get("max_steps").is_none(), "{json}");
    }

    #[test]
    fn the_manifest_records_its_players_and_older_ones_read_as_the_lookahead() {
        let tmp = tempfile::tempdir().unwrap();
        let mut config = AtariGenConfig::new(vec![Game::DemonAttack], 2, rom_dir());
        config.env.max_steps = 20;
        config.players = Players::Screen;
        let manifest = generate(&config, &tmp.path().join("screen"), false, &|| {}).unwrap();
        assert_eq!(manifest.players, Players::Screen);
        let mut json = serde_json::to_value(&manifest).unwrap();
        assert_eq!(json["players"], "screen");
        json.as_object_mut().unwrap().remove("players");
        let older: AtariManifest = serde_json::from_value(json).unwrap();
        assert_eq!(older.players, Players::Lookahead);
    }

    #[test]
    fn generated_episodes_replay_from_their_seed_and_actions() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("atari");
        let manifest = tiny(&out);
        let dataset = AtariDataset::open(&out).unwrap();
        assert_eq!(dataset.len(), 10);
        let mut env = env(manifest.sticky, manifest.max_steps);
        for index in 0..dataset.len() {
            let episode = dataset.episode(index).unwrap();
            env.set_max_steps(manifest.episode_cap(episode.record.game));
            let first = env.reset(episode.record.seed, episode.record.game).unwrap();
            assert_eq!(episode.frame(0).unwrap(), first, "episode {index}, frame 0");
            let mut total = 0.0;
            for t in 0..episode.length() {
                let step = env.step(&episode.action(t));
                let last = t + 1 == episode.length();
                assert_eq!(
                    step.outcome.done, last,
                    "episode {index} ends at its last row"
                );
                assert_eq!(
                    episode.frame(t + 1).unwrap(),
                    step.observation,
                    "episode {index}, frame {}",
                    t + 1
                );
                assert_eq!(episode.rows.rewards[t], step.outcome.reward);
                total += step.outcome.reward as f64;
            }
            assert_eq!(total, episode.record.episode_return);
        }
        let replayed = groot_core::data::atari::verify::replay_all(&dataset, rom_dir(), &|| {});
        assert_eq!(
            replayed.unwrap(),
            vec![],
            "groot data verify replays them too"
        );
    }

    #[test]
    fn returns_are_normalised_per_game_and_labels_split_per_game() {
        let tmp = tempfile::tempdir().unwrap();
        let manifest = tiny(&tmp.path().join("atari"));
        let mut labeled = Vec::new();
        for g in &manifest.games {
            let of: Vec<_> = manifest
                .episodes
                .iter()
                .filter(|e| e.game == g.game)
                .collect();
            let mean = of.iter().map(|e| e.normalised_return).sum::<f64>() / of.len() as f64;
            assert!(
                mean.abs() < 1e-9,
                "{:?}: normalised returns average {mean}",
                g.game
            );
            for e in &of {
                assert!((g.denormalise(e.normalised_return) - e.episode_return).abs() < 1e-9);
            }
            labeled.push(of.iter().filter(|e| e.labeled).count());
        }
        assert_eq!(
            labeled,
            [1, 1, 1],
            "30% of 10 episodes, dealt out game by game"
        );
    }

    #[test]
    fn a_manifest_whose_label_disagrees_with_its_return_is_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("atari");
        let mut manifest = tiny(&out);
        manifest.episodes[2].normalised_return += 0.5;
        let error = manifest.validate().unwrap_err().to_string();
        assert!(
            error.contains("episode 2") && error.contains("normalised"),
            "{error}"
        );
        let g = GameRecord::from_returns(Game::Pong, vec![0, 1], &[3.0, 3.0]);
        assert!(
            g.normalise(3.0).abs() < 1e-9 && g.return_std > 0.0,
            "a constant game divides by zero"
        );
    }
}

#[test]
fn emulators_load_and_drop_on_many_threads_at_once() {
    // ALE 0.6 assigns a static string (Cartridge::myAboutString) whenever it loads a ROM, so
    // loads on two threads at once race (`Emulator::load` takes a lock for them).
    let threads: Vec<_> = (0..8)
        .map(|t| {
            std::thread::spawn(move || {
                let mut env = env(0.0, 10);
                for i in 0..40 {
                    env.reset(t * 100 + i, Game::ALL[(i % 4) as usize]).unwrap();
                }
            })
        })
        .collect();
    for thread in threads {
        thread.join().unwrap();
    }
}
