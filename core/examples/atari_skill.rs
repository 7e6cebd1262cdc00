//! Mean episode return of groot's graded players per skill:
//! `atari_skill GAME [EPISODES] [MAX_STEPS] [PLAYERS]` (PLAYERS: lookahead, screen or guard).
use groot_core::env::Environment;
use groot_core::env::atari::{Atari, AtariConfig, Game, Players, RomDir, players};
fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let game = Game::parse(&args.next().unwrap_or("breakout".into()))?;
    let episodes: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(3);
    let max_steps: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(2000);
    let who = args
        .next()
        .map(|a| Players::parse(&a))
        .transpose()?
        .unwrap_or_default();
    let skills: Vec<f32> = std::env::var("SKILLS")
        .unwrap_or("0,0.5,1".into())
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let mut env = Atari::new(AtariConfig {
        max_steps,
        ..AtariConfig::data(RomDir::resolve(None)?)
    });
    for skill in skills {
        let t = std::time::Instant::now();
        let mut returns = Vec::new();
        let mut steps = 0;
        for seed in 0..episodes {
            env.reset(seed, game)?;
            let mut player = players::player(who, game, skill, seed);
            let mut ret = 0.0;
            loop {
                let a = player.act(&mut env);
                let t = env.step(&a);
                ret += t.outcome.reward;
                if t.outcome.done {
                    break;
                }
            }
            steps += env.steps();
            returns.push(ret);
        }
        let mean = returns.iter().sum::<f32>() / returns.len() as f32;
        println!(
            "{} skill {skill}: mean {mean:.1} {returns:?} ({steps} steps, {:.1} s)",
            game.name(),
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
