//! The bundled Atari demo (assets/demo-atari/, feature `atari`): a WSL checkpoint `groot
//! train` wrote on four games, with its games' statistics and no frame of a game. With the
//! ROMs fetched it plays every game at a return, deterministically from a seed, `groot
//! rollout` writes a GIF of one game played at a return, and the inspector opens it on the
//! return panel.
#![cfg(feature = "atari")]

use std::path::{Path, PathBuf};

use groot::inspector::Tab;
use groot_core::env::atari::{Game, RomDir};
use groot_core::eval::atari::{ReturnEval, evaluate_returns};
use groot_core::eval::returns::ReturnInstruction;
use groot_core::model::Agent;
use groot_core::train::atari::read_games;

mod common;
use common::groot;

fn run() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo-atari/run")
}

const GAMES: [Game; 4] = [
    Game::Breakout,
    Game::Pong,
    Game::DemonAttack,
    Game::NameThisGame,
];

#[test]
fn the_bundled_atari_run_keeps_its_four_games_and_no_frames() {
    let kept = read_games(&run()).unwrap().expect("games.json");
    let games: Vec<Game> = kept.games.iter().map(|g| g.game).collect();
    assert_eq!(games, GAMES);
    assert!(
        kept.games
            .iter()
            .all(|g| g.return_std > 0.0 && g.return_mean.is_finite())
    );
    let agent = Agent::load(&run()).unwrap();
    assert_eq!(agent.config().action_bins, 18, "ALE's action numbers");
    // Shipped: weights, config, tokenizer, statistics and logs; never a shard of frames.
    for entry in walk(&run()) {
        let name = entry.to_string_lossy().into_owned();
        assert!(!name.contains("episodes-"), "{name}: a dataset shard");
        let size = std::fs::metadata(&entry).unwrap().len();
        assert!(size < 10 << 20, "{name}: {size} bytes");
    }
}

#[test]
fn the_bundled_atari_run_plays_every_game_at_a_return_from_its_seed() {
    let agent = Agent::load(&run()).unwrap();
    let kept = read_games(&run()).unwrap().unwrap();
    let eval = ReturnEval {
        roms: RomDir::fetched(&GAMES).unwrap(),
        games: GAMES.to_vec(),
        targets: vec![-1.0, 1.0],
        rollouts: 1,
        max_steps: 25,
        seed: 2,
        greedy: false,
    };
    let instruction = ReturnInstruction::Return;
    let one = evaluate_returns(&agent, &kept.games, None, instruction, &eval, || {}).unwrap();
    let two = evaluate_returns(&agent, &kept.games, None, instruction, &eval, || {}).unwrap();
    assert_eq!(one, two);
    assert_eq!(one.len(), 4);
    for game in &one {
        let record = kept.games.iter().find(|g| g.game == game.game).unwrap();
        for t in &game.targets {
            assert_eq!(t.returns.len(), 1);
            assert!((record.normalise(t.returns[0]) - t.normalised[0]).abs() < 1e-12);
        }
    }
}

#[test]
fn the_inspector_opens_the_bundled_atari_run_on_the_return_panel() {
    let h = common::harness(&[run()]);
    let app = h.state();
    assert!(app.errors().is_empty(), "{:?}", app.errors());
    assert_eq!(app.tab, Tab::Returns);
}

#[test]
fn a_rollout_of_the_bundled_atari_run_is_a_gif_of_every_step_from_its_seed() {
    RomDir::fetched(&GAMES).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let demo = run();
    let play = |gif: &str| {
        let gif = tmp.path().join(gif);
        let args = [
            "rollout",
            "--ckpt",
            demo.to_str().unwrap(),
            "--game",
            "pong",
        ];
        let more = [
            "--target",
            "1",
            "--max-steps",
            "30",
            "--scale",
            "2",
            "--seed",
            "3",
        ];
        let out = groot(&[&args[..], &more[..], &["--gif", gif.to_str().unwrap()]].concat());
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout).replace(gif.to_str().unwrap(), "GIF");
        (text, std::fs::read(gif).unwrap())
    };
    let (first, bytes) = play("a.gif");
    assert_eq!(
        (first.clone(), bytes.clone()),
        play("b.gif"),
        "the same seed"
    );
    assert!(
        first.contains("pong (seed 3), told return +1.00"),
        "{first}"
    );
    let steps = common::number_after(&first, " in ");
    assert_eq!(steps, 30, "{first}");
    use image::AnimationDecoder;
    let decoder = image::codecs::gif::GifDecoder::new(std::io::Cursor::new(bytes)).unwrap();
    let frames = decoder.into_frames().collect_frames().unwrap();
    assert_eq!(
        frames.len(),
        steps + 1,
        "the first observation and one after each step"
    );
    assert_eq!(
        frames[0].buffer().dimensions(),
        (168, 168),
        "84 x 84, twice"
    );

    let bad = groot(&[
        "rollout",
        "--ckpt",
        demo.to_str().unwrap(),
        "--game",
        "seaquest",
        "--gif",
        "x.gif",
    ]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        !bad.status.success() && err.contains("--game seaquest"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            files.extend(walk(&path));
        } else {
            files.push(path);
        }
    }
    files
}
