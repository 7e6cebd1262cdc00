//! Does an Atari run's video posterior read an episode's return off its frames?
//! `atari_placement RUN DATA [EPISODES]`: for up to EPISODES episodes of each game (default
//! 60), held out by the run and trained on apart, the posterior mean e(z | o_1:N) of the
//! whole episode is placed on the return's curve: the r in [-3, 3] (steps of 0.02) whose
//! e(z | r) mean is nearest. Per game and split: Spearman's correlation between that r and
//! the episode's normalised return, their mean absolute gap, and the mean distance from the
//! posterior mean to the curve against the curve's own spread (the mean distance between
//! e(z | -1) and e(z | +1)).
use std::path::Path;

use groot_core::data::atari::AtariDataset;
use groot_core::eval::returns::References;
use groot_core::eval::stats::spearman;
use groot_core::model::Agent;
use groot_core::run::HeldOut;

fn distance(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| ((x - y) as f64).powi(2))
        .sum::<f64>()
        .sqrt()
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(
        args.len() >= 2,
        "usage: atari_placement RUN DATA [EPISODES]"
    );
    let run = Path::new(&args[0]);
    let agent = Agent::load(run)?;
    let dataset = AtariDataset::open(Path::new(&args[1]))?;
    let per_game: usize = args.get(2).map(|a| a.parse()).transpose()?.unwrap_or(60);
    let held = HeldOut::read(run)?
        .ok_or_else(|| anyhow::anyhow!("{}: no validation.json", run.display()))?;
    let grid: Vec<f64> = (0..=300).map(|k| -3.0 + 0.02 * k as f64).collect();
    let curve: Vec<Vec<f32>> = grid
        .iter()
        .map(|&r| agent.encode_return(r as f32).mu)
        .collect();
    let spread = distance(&agent.encode_return(-1.0).mu, &agent.encode_return(1.0).mu);
    println!(
        "{}: e(z | -1) to e(z | +1) is {spread:.3} apart",
        run.display()
    );
    println!("  game           split      episodes  Spearman  |r - level|  to the curve");
    for game in dataset.manifest().games.iter().map(|g| g.game) {
        let of_game = |i: &usize| dataset.manifest().episodes[*i].game == game;
        let held_out: Vec<usize> = held.validation.iter().copied().filter(of_game).collect();
        let trained: Vec<usize> = (0..dataset.len())
            .filter(|i| !held.validation.contains(i) && of_game(i))
            .collect();
        for (split, episodes) in [("held out", held_out), ("trained", trained)] {
            let episodes: Vec<usize> = episodes.into_iter().take(per_game).collect();
            if episodes.is_empty() {
                continue;
            }
            let refs = References::embed(&agent, &dataset, &episodes, || {})?;
            let placed: Vec<(f64, f64)> = refs
                .latents
                .iter()
                .map(|z| {
                    let gaps = curve.iter().map(|c| distance(z, c));
                    let (k, gap) = gaps
                        .enumerate()
                        .min_by(|a, b| a.1.total_cmp(&b.1))
                        .expect("a grid");
                    (grid[k], gap)
                })
                .collect();
            let r: Vec<f64> = placed.iter().map(|p| p.0).collect();
            let n = r.len() as f64;
            let gap = r
                .iter()
                .zip(&refs.levels)
                .map(|(a, b)| (a - b).abs())
                .sum::<f64>()
                / n;
            let off = placed.iter().map(|p| p.1).sum::<f64>() / n;
            let rho = spearman(&r, &refs.levels).unwrap_or(f64::NAN);
            println!(
                "  {:<13}  {split:<9}  {:8}  {rho:+8.2}  {gap:11.2}  {off:12.3}",
                game.name(),
                episodes.len()
            );
        }
    }
    Ok(())
}
