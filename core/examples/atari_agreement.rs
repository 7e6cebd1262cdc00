//! Does a trained Atari agent do what its demonstrator would, in the states it reaches?
//! `atari_agreement RUN GAME TARGET [ROLLOUTS] [MAX_STEPS] [PLAYERS]`: the agent plays
//! ROLLOUTS episodes on the latent of normalised return TARGET (`prior`: the prior's),
//! sampling its actions as `groot eval` does; at every step the game's skill-1 player
//! (PLAYERS: lookahead, screen or guard) says what it would do there. Per scripted action:
//! how often the script wanted it, the agent's mean probability of it (over the minimal
//! set), how often the agent took it, how often it was the agent's most probable, and which
//! actions (ALE numbers) were. At Demon Attack, steps on which the guard would step away
//! from a laser count apart, as `dodge`. Then the rollouts' mean length and return.
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;

use groot_core::env::atari::players::{self, Player};
use groot_core::env::atari::preprocess::{Resizer, STACK, stacked_frame};
use groot_core::env::atari::{Atari, AtariConfig, Game, OBSERVATION_SIDE, Players, RomDir};
use groot_core::env::{Environment, Frame};
use groot_core::model::Agent;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// One rollout: its emulator, the script that shadows it, its last observations.
struct Lane {
    env: Atari,
    script: Box<dyn Player>,
    history: VecDeque<Vec<u8>>,
    episode_return: f64,
}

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
    let config = AtariConfig {
        sticky: 0.0,
        max_steps,
        ..AtariConfig::data(RomDir::resolve(None)?)
    };
    let side = agent.config().image_size;
    let resizer = Resizer::new(
        OBSERVATION_SIDE as usize,
        OBSERVATION_SIDE as usize,
        side,
        side,
    );
    let mut lanes = Vec::new();
    for seed in 0..rollouts {
        let mut env = Atari::new(config.clone());
        env.reset(1_000 + seed, game)?;
        let first = resizer.resize(env.observation());
        lanes.push(Lane {
            script: players::player(who, game, 1.0, seed),
            env,
            history: VecDeque::from([first]),
            episode_return: 0.0,
        });
    }
    let frame = |lane: &Lane| {
        let t = lane.history.len() - 1;
        stacked_frame(t, side as u32, |k| lane.history[k].as_slice())
    };
    let zs = lanes
        .iter()
        .map(|lane| match args[2].as_str() {
            "prior" => Ok(agent.encode_prior(&frame(lane))?.mu),
            target => Ok(agent.encode_return(target.parse()?).mu),
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut batch = agent.lanes(&zs)?;
    let allowed: Vec<usize> = lanes[0]
        .env
        .ale_actions()
        .iter()
        .map(|&a| a as usize)
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut tallies: BTreeMap<(bool, usize), Tally> = BTreeMap::new();
    let dodging =
        |env: &Atari| game == Game::DemonAttack && players::demon_guard_dodges(env.screen());
    let (mut alive, mut steps) = ((0..lanes.len()).collect::<Vec<_>>(), 0usize);
    while !alive.is_empty() {
        let frames: Vec<Frame> = alive.iter().map(|&i| frame(&lanes[i])).collect();
        let distributions = batch.step(&frames.iter().collect::<Vec<_>>())?;
        let mut keep = Vec::new();
        for (row, (&i, d)) in alive.iter().zip(&distributions).enumerate() {
            let lane = &mut lanes[i];
            let wanted = allowed[lane.script.act(&mut lane.env)];
            let total: f32 = allowed.iter().map(|&a| d.probs[0][a]).sum();
            let taken = d.choose_among(&allowed, false, &mut rng);
            let first = d.choose_among(&allowed, true, &mut rng);
            let tally = tallies.entry((dodging(&lane.env), wanted)).or_default();
            tally.wanted += 1;
            tally.probability += (d.probs[0][wanted] / total) as f64;
            tally.taken += usize::from(taken == wanted);
            tally.first += usize::from(first == wanted);
            *tally.instead.entry(first).or_default() += 1;
            let index = allowed.iter().position(|&a| a == taken).expect("allowed");
            let step = lane.env.step(&index);
            lane.episode_return += step.outcome.reward as f64;
            if lane.history.len() == STACK {
                lane.history.pop_front();
            }
            lane.history
                .push_back(resizer.resize(lane.env.observation()));
            steps += 1;
            if !step.outcome.done {
                keep.push(row);
            }
        }
        alive = keep.iter().map(|&row| alive[row]).collect();
        batch.keep(&keep);
    }
    println!(
        "{} at {} ({rollouts} rollouts, script: {who:?} at skill 1)",
        game.name(),
        args[2]
    );
    println!("  scripted  wanted  agent's p  agent took it  agent's most probable (its choices)");
    for ((dodge, action), t) in &tallies {
        let action = format!("{action}{}", if *dodge { " dodge" } else { "" });
        let share = |n: usize| 100.0 * n as f64 / t.wanted as f64;
        println!(
            "  {action:<8}  {:5.1}%  {:9.3}  {:12.1}%  {:20.1}%  ({})",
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
    let mean_return = lanes.iter().map(|l| l.episode_return).sum::<f64>() / lanes.len() as f64;
    println!(
        "  {:.0} steps and return {mean_return:.0} per rollout",
        steps as f64 / lanes.len() as f64
    );
    Ok(())
}
