//! Does an Atari policy read its frames? On held-out episodes of a run's dataset: BC per
//! action of the policy (on the prior's z) against the episodes' own action frequencies, the
//! same policy on a blank frame, and how far its distribution moves from step to step.
//!
//! `cargo run --release -p groot-core --example atari_sensitivity -- RUN DATASET [EPISODES]`

use groot_core::data::atari::AtariDataset;
use groot_core::env::Frame;
use groot_core::model::Agent;
use groot_core::run::HeldOut;
use groot_core::train::AtariCorpus;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let (run, data) = (args.next().expect("RUN"), args.next().expect("DATASET"));
    let count: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(10);
    let mut agent = Agent::load(std::path::Path::new(&run))?;
    let dataset = AtariDataset::open(std::path::Path::new(&data))?;
    let held = HeldOut::read(std::path::Path::new(&run))?.expect("validation.json");
    let episodes: Vec<usize> = held.validation.iter().copied().take(count).collect();
    let corpus = AtariCorpus::load_episodes(&dataset, agent.config(), &episodes)?;
    let side = agent.config().image_size as u32;
    let blank = Frame {
        width: side,
        height: side,
        rgb: vec![0; (side * side * 3) as usize],
    };
    let (mut bc, mut bc_blank, mut moved, mut steps) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    let mut counts = vec![0.0f64; 18];
    let mut taken = Vec::new();
    for (k, &i) in episodes.iter().enumerate() {
        let e = dataset.episode(i)?;
        let actions = &dataset
            .manifest()
            .game(e.record.game)
            .expect("its game")
            .actions;
        let z = agent.encode_prior(&corpus.frame(k, 0))?.mu;
        let mut previous: Option<Vec<f32>> = None;
        agent.reset(&z)?;
        for t in 0..corpus.steps(k) {
            let a = actions[e.action(t)] as usize;
            let p = agent.step(&corpus.frame(k, t))?.probs[0].clone();
            bc -= f64::from(p[a].max(1e-12)).ln();
            if let Some(q) = &previous {
                moved += 0.5
                    * p.iter()
                        .zip(q)
                        .map(|(x, y)| f64::from((x - y).abs()))
                        .sum::<f64>();
            }
            previous = Some(p);
            counts[a] += 1.0;
            taken.push(a);
            steps += 1;
        }
        agent.reset(&z)?;
        for t in 0..corpus.steps(k) {
            let a = actions[e.action(t)] as usize;
            let p = agent.step(&blank)?.probs[0].clone();
            bc_blank -= f64::from(p[a].max(1e-12)).ln();
        }
    }
    let n = steps as f64;
    let marginal: f64 = taken.iter().map(|&a| -(counts[a] / n).ln()).sum::<f64>() / n;
    println!(
        "{} held-out episodes, {steps} steps of {data}",
        episodes.len()
    );
    println!(
        "  BC per action, policy on its frames (prior's z): {:.4}",
        bc / n
    );
    println!(
        "  BC per action, policy on a blank frame:          {:.4}",
        bc_blank / n
    );
    println!("  BC per action, the episodes' action frequencies: {marginal:.4}");
    println!(
        "  mean total variation of pi between consecutive steps: {:.4}",
        moved / n
    );
    Ok(())
}
