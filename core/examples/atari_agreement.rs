//! Does a trained Atari agent do what its demonstrator would, in the states it reaches?
//! `atari_agreement RUN GAME TARGET [ROLLOUTS] [MAX_STEPS] [PLAYERS]`: the agent plays
//! ROLLOUTS episodes on the latent of normalised return TARGET (`prior`: the prior's) as
//! `groot eval` plays its rollouts (sampled actions), from seeds 1,000 on; at every step
//! the game's skill-1 player (PLAYERS: lookahead, screen or guard) says what it would do
//! there. Per scripted action: how often the script wanted it, the agent's mean probability
//! of it (over the minimal set), how often the agent took it, how often it was the agent's
//! most probable, and which actions (ALE numbers) were. At Demon Attack, steps on which the
//! guard would step away from a laser count apart, as `dodge`, by how many screen columns
//! the laser is from the cannon's centre and whether the step leads home (the column the
//! guard holds), away from it, or starts there. Then the rollouts' mean length and return.
use std::collections::BTreeMap;
use std::path::Path;

use groot_core::env::Frame;
use groot_core::env::atari::players::{self, Player};
use groot_core::env::atari::{Game, Players, RomDir};
use groot_core::eval::atari::{ReturnEval, play_watched};
use groot_core::model::Agent;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Per scripted action: steps it was wanted, the agent's summed probability of it, steps
/// the agent took it.
#[derive(Default)]
struct Tally {
    wanted: usize,
    probability: f64,
    taken: usize,
    /// Steps on which it was the agent's most probable action.
    first: usize,
    /// The agent's most probable actions on those steps, by ALE number.
    instead: BTreeMap<usize, usize>,
}

/// A dodge by how far the laser is from the cannon's centre (screen columns) and whether
/// stepping away from it leads home ([`players::GUARD_HOME`]), away, or starts there.
fn dodge_kind((cannon, laser): (f32, f32)) -> (&'static str, &'static str) {
    let near = if (laser - cannon).abs() <= 5.0 {
        "1-5"
    } else {
        "6-10"
    };
    let home_left = players::GUARD_HOME < cannon;
    let way = if (players::GUARD_HOME - cannon).abs() <= 3.0 {
        "at home"
    } else if (laser >= cannon) == home_left {
        "homeward"
    } else {
        "outward"
    };
    (near, way)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(
        args.len() >= 3,
        "usage: atari_agreement RUN GAME TARGET [ROLLOUTS] [MAX_STEPS] [PLAYERS]"
    );
    let agent = Agent::load(Path::new(&args[0]))?;
    let game = Game::parse(&args[1])?;
    let rollouts: u64 = args.get(3).map(|a| a.parse()).transpose()?.unwrap_or(8);
    let max_steps: usize = args.get(4).map(|a| a.parse()).transpose()?.unwrap_or(3000);
    let who = args
        .get(5)
        .map(|a| Players::parse(a))
        .transpose()?
        .unwrap_or(Players::Guard);
    let eval = ReturnEval {
        roms: RomDir::resolve(None)?,
        games: vec![game],
        targets: Vec::new(),
        rollouts: rollouts as usize,
        max_steps,
        seed: 0,
        greedy: false,
    };
    let mut scripts: Vec<Box<dyn Player>> = (0..rollouts)
        .map(|seed| players::player(who, game, 1.0, seed))
        .collect();
    let z = |_: usize, first: &Frame| match args[2].as_str() {
        "prior" => Ok(agent.encode_prior(first)?.mu),
        target => Ok(agent.encode_return(target.parse()?).mu),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut tallies: BTreeMap<(Option<(&str, &str)>, usize), Tally> = BTreeMap::new();
    let seeds: Vec<u64> = (0..rollouts).map(|k| 1_000 + k).collect();
    let ended = play_watched(&agent, game, &eval, &seeds, z, |w| {
        let wanted = w.allowed[scripts[w.lane].act(w.env)];
        let dodge = (game == Game::DemonAttack)
            .then(|| players::demon_guard_laser(w.env.screen()))
            .flatten()
            .map(dodge_kind);
        let total: f32 = w.allowed.iter().map(|&a| w.policy.probs[0][a]).sum();
        let first = w.policy.choose_among(w.allowed, true, &mut rng);
        let tally = tallies.entry((dodge, wanted)).or_default();
        tally.wanted += 1;
        tally.probability += (w.policy.probs[0][wanted] / total) as f64;
        tally.taken += usize::from(w.action == wanted);
        tally.first += usize::from(first == wanted);
        *tally.instead.entry(first).or_default() += 1;
    })?;
    let steps: usize = ended.iter().map(|e| e.steps).sum();
    println!(
        "{} at {} ({rollouts} rollouts, script: {who:?} at skill 1)",
        game.name(),
        args[2]
    );
    println!(
        "  scripted                wanted  agent's p  agent took it  agent's most probable (its choices)"
    );
    for ((dodge, action), t) in &tallies {
        let action = match dodge {
            Some((near, way)) => format!("{action} dodge {near} {way}"),
            None => action.to_string(),
        };
        let share = |n: usize| 100.0 * n as f64 / t.wanted as f64;
        println!(
            "  {action:<22}  {:5.1}%  {:9.3}  {:12.1}%  {:20.1}%  ({})",
            100.0 * t.wanted as f64 / steps as f64,
            t.probability / t.wanted as f64,
            share(t.taken),
            share(t.first),
            t.instead
                .iter()
                .map(|(a, n)| format!("{a}: {:.0}%", share(*n)))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let mean_return = ended.iter().map(|e| e.episode_return).sum::<f64>() / ended.len() as f64;
    println!(
        "  {:.0} steps and return {mean_return:.0} per rollout",
        steps as f64 / ended.len() as f64
    );
    Ok(())
}
