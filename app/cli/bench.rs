//! `groot bench`: the inspector's speed targets, measured headlessly (docs/design.md §9.2): start-up
//! to the first frame, frame time while a rollout plays, and t-SNE at the sizes the
//! explorer maps.

use std::path::PathBuf;
use std::time::Instant;

use clap::{Args, Subcommand};
use groot_core::data::Dataset;
use groot_core::latent::{TsneOptions, embed_dataset, knn_preservation, ten_clusters, tsne};
use groot_core::model::Agent;
use groot_core::model::agent::Decoding;
use groot_core::train::batch::Corpus;

use crate::inspector::rollout::Source;
use crate::inspector::{Panel, Tab, demo_paths, headless};

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Start-up to the first frame, and per-frame UI and render time while a rollout plays.
    Inspector(InspectorArgs),
    /// t-SNE time for each point count.
    Tsne(TsneArgs),
    /// Training segments/s by phase, optionally profiled by operation and beside PyTorch.
    Train(super::bench_train::TrainBenchArgs),
    /// Reading a reference video (GIF, MP4, PNG folder, DATASET#EPISODE) as the rollout does.
    Video(VideoArgs),
    /// One policy step (`Agent::step`) by its place in the episode, optionally profiled.
    Policy(PolicyArgs),
    /// `groot eval`'s rollouts (text instructions, every family), timed and optionally profiled.
    Eval(EvalBenchArgs),
}

#[derive(Args, Debug, Clone)]
pub struct EvalBenchArgs {
    /// The checkpoint (default: the bundled demo's).
    #[arg(long)]
    ckpt: Option<PathBuf>,
    /// Episodes per family (`groot eval --episodes`; 50 is 250 episodes in all).
    #[arg(long, default_value_t = 50)]
    episodes: usize,
    /// Timed rounds (the median is printed).
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    /// Also sample one more round's CPU time by kind of operation (every thread).
    #[arg(long)]
    profile: bool,
}

#[derive(Args, Debug, Clone)]
pub struct PolicyArgs {
    /// The checkpoint (default: the bundled demo's).
    #[arg(long)]
    ckpt: Option<PathBuf>,
    /// Episodes, each of --steps steps on a fresh tabletop layout under its prior's z.
    #[arg(long, default_value_t = 10)]
    episodes: u64,
    /// Steps per episode.
    #[arg(long, default_value_t = 200)]
    steps: usize,
    /// Also sample the steps' CPU time by kind of operation (on one thread).
    #[arg(long)]
    profile: bool,
}

#[derive(Args, Debug)]
pub struct VideoArgs {
    /// The video.
    path: PathBuf,
    /// The model's frame size it is resized to.
    #[arg(long, default_value_t = 64)]
    size: u32,
    /// Times to read it (the median is printed).
    #[arg(long, default_value_t = 3)]
    rounds: usize,
}

#[derive(Args, Debug)]
pub struct InspectorArgs {
    /// Frames to time while the rollout plays.
    #[arg(long, default_value_t = 200)]
    frames: usize,
}

#[derive(Args, Debug)]
pub struct TsneArgs {
    /// Point counts, comma-separated.
    #[arg(long, default_value = "1000,5000,10000")]
    points: String,
    /// Map real latents: this run's videos and texts of --data (half of each count each).
    #[arg(long, requires = "data")]
    ckpt: Option<PathBuf>,
    /// The dataset to embed.
    #[arg(long, requires = "ckpt")]
    data: Option<PathBuf>,
}

pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::Inspector(args) => inspector(args),
        BenchCommand::Tsne(args) => tsne_times(args),
        BenchCommand::Train(args) => super::bench_train::run(args),
        BenchCommand::Video(args) => video_times(args),
        BenchCommand::Policy(args) => policy_times(args),
        BenchCommand::Eval(args) => eval_times(args),
    }
}

/// Seconds of `groot eval --instruction text` on every family, seed 0, round by round, and
/// optionally a profile of one more round.
fn eval_times(args: EvalBenchArgs) -> anyhow::Result<()> {
    use groot_core::env::tabletop::{TabletopConfig, tasks::Family};
    use groot_core::eval::{Condition, InstructionKind, References, evaluate, overall};
    anyhow::ensure!(
        args.episodes >= 1 && args.rounds >= 1,
        "--episodes and --rounds must be at least 1"
    );
    let run = args.ckpt.clone().unwrap_or_else(|| demo_paths()[0].clone());
    anyhow::ensure!(
        !groot_core::train::atari::is_atari_run(&run),
        "--ckpt: {} is an Atari run; this times tabletop evaluation",
        run.display()
    );
    let agent = Agent::load(&run).map_err(|e| anyhow::anyhow!("--ckpt: {e:#}"))?;
    let size = agent.config().image_size as u32;
    let tabletop = TabletopConfig {
        width: size,
        height: size,
        ..TabletopConfig::default()
    };
    let condition = Condition {
        kind: InstructionKind::Text,
        references: References::Random,
    };
    let once = || {
        evaluate(
            &agent,
            &tabletop,
            condition,
            &Family::ALL,
            args.episodes,
            0,
            0,
            Decoding::Mode,
            &|| {},
        )
    };
    let mut seconds = Vec::new();
    let mut success = 0.0;
    for _ in 0..args.rounds {
        let start = Instant::now();
        success = overall(&once()?).rate();
        seconds.push(start.elapsed().as_secs_f64());
    }
    seconds.sort_by(f64::total_cmp);
    println!(
        "{}: {} episodes (text, seed 0; success {:.1}%) in {:.2} s (median of {}; {:.2}-{:.2} s), on {} threads",
        run.display(),
        args.episodes * Family::ALL.len(),
        100.0 * success,
        seconds[seconds.len() / 2],
        seconds.len(),
        seconds[0],
        seconds[seconds.len() - 1],
        rayon::current_num_threads()
    );
    if args.profile {
        let mut profile = crate::profile::Profile::default();
        crate::profile::sample(&mut profile, once)??;
        println!("profile, CPU samples by kind:");
        print!("{}", profile.table(3));
    }
    Ok(())
}

/// Milliseconds of each `Agent::step` of seeded episodes, indexed by step.
/// Milliseconds of `Agent::step` at each place of each episode, and of recomputing the
/// policy over the first frame's one-step history without memory (observe + policy, the
/// log-probabilities read out), timed on the same frame just before the episode's first step.
fn time_steps(agent: &mut Agent, args: &PolicyArgs) -> anyhow::Result<(Vec<Vec<f64>>, Vec<f64>)> {
    use groot_core::env::Environment;
    use groot_core::env::tabletop::{Tabletop, TabletopConfig, TaskSpec, tasks::Family};
    let mut env = Tabletop::new(TabletopConfig::default())?;
    let mut times = vec![Vec::new(); args.steps];
    let mut recomputed = Vec::new();
    for seed in 0..args.episodes {
        let family = Family::ALL[seed as usize % Family::ALL.len()];
        let mut observation = env.reset(seed, TaskSpec::Family(family))?;
        let z = agent.encode_prior(&observation)?.mu;
        let start = Instant::now();
        recompute(agent, &observation, &z)?;
        recomputed.push(ms(start.elapsed()));
        agent.reset(&z)?;
        for slot in times.iter_mut() {
            let start = Instant::now();
            let action = agent.step(&observation)?.mode();
            slot.push(ms(start.elapsed()));
            observation = env.step(&action).observation;
        }
    }
    Ok((times, recomputed))
}

/// The policy at `frame` recomputed from its one-frame history, as a model without memory
/// would act (criterion's `recompute/t=1`).
fn recompute(agent: &Agent, frame: &groot_core::env::Frame, z: &[f32]) -> anyhow::Result<()> {
    use burn::tensor::{Tensor, TensorData};
    let tokens = agent.model().observe(agent.patches(&[frame])?);
    let z = Tensor::<2>::from_data(TensorData::new(z.to_vec(), [1, z.len()]), &tokens.device());
    let (log_probs, _) = agent
        .model()
        .policy(z, tokens, &groot_core::model::Memory::default());
    log_probs.into_data();
    Ok(())
}

fn policy_times(args: PolicyArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.episodes >= 1 && args.steps >= 2,
        "--episodes must be >= 1 and --steps >= 2"
    );
    let run = args.ckpt.clone().unwrap_or_else(|| demo_paths()[0].clone());
    let mut agent = Agent::load(&run).map_err(|e| anyhow::anyhow!("--ckpt: {e:#}"))?;
    time_steps(
        &mut agent,
        &PolicyArgs {
            episodes: 1,
            ckpt: None,
            ..args
        },
    )?; // warm-up
    let (times, recomputed) = time_steps(&mut agent, &args)?;
    println!(
        "{}: {} episodes of {} steps",
        run.display(),
        args.episodes,
        args.steps
    );
    let report = |name: &str, range: std::ops::Range<usize>| {
        let mut all: Vec<f64> = times[range].iter().flatten().copied().collect();
        println!("  {name:<14} {}", summary(&mut all));
    };
    report("t = 1", 0..1);
    report("t = 2..50", 1..50.min(args.steps));
    report(
        &format!("t = 51..{}", args.steps),
        50.min(args.steps - 1)..args.steps,
    );
    report("every step", 0..args.steps);
    println!(
        "  {:<14} {}",
        "t = 1, recomputed",
        summary(&mut recomputed.clone())
    );
    if args.profile {
        let mut profile = crate::profile::Profile::default();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
        let start = Instant::now();
        pool.install(|| crate::profile::sample(&mut profile, || time_steps(&mut agent, &args)))??;
        let steps = args.episodes as f64 * args.steps as f64;
        println!(
            "profile on one thread ({:.2} ms a step with the environment), CPU samples by kind:",
            ms(start.elapsed()) / steps
        );
        print!("{}", profile.table(3));
    }
    Ok(())
}

fn video_times(args: VideoArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.rounds >= 1, "--rounds must be at least 1");
    let mut times = Vec::new();
    let mut frames = 0;
    for _ in 0..args.rounds {
        let t = Instant::now();
        frames = crate::video::load(&args.path, args.size)?.frames.len();
        times.push(ms(t.elapsed()));
    }
    println!(
        "{}: {frames} frames kept at {}x{}; read in {}",
        args.path.display(),
        args.size,
        args.size,
        summary(&mut times)
    );
    Ok(())
}

fn inspector(args: InspectorArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.frames >= 10, "--frames must be at least 10");
    let start = Instant::now();
    let mut h = headless::harness(&demo_paths());
    let first_pass = start.elapsed();
    h.render().map_err(|e| anyhow::anyhow!("rendering: {e}"))?;
    let first_frame = start.elapsed();
    headless::settle(&mut h)?;
    let loaded = start.elapsed();
    println!(
        "start-up: first UI pass {:.0} ms, first rendered frame (with wgpu set-up) {:.0} ms, demo loaded and every panel computed {:.0} ms",
        ms(first_pass),
        ms(first_frame),
        ms(loaded)
    );

    let app = h.state_mut();
    app.tab = Tab::Rollout;
    app.rollout.speed = 60.0;
    app.rollout.reset();
    headless::settle(&mut h)?;
    play(&mut h, args.frames, "while the rollout plays")?;
    // A video instruction (its reference drawn beside the frame) while the explorer embeds
    // and maps every demo episode again on a worker.
    let app = h.state_mut();
    app.rollout.source = Source::Demonstration;
    app.rollout.reset();
    headless::settle(&mut h)?;
    h.state_mut().explorer.compute();
    play(
        &mut h,
        args.frames,
        "while a demonstration-instructed rollout plays beside its reference and t-SNE runs",
    )?;
    let mapping = if h.state().explorer.busy() {
        "still running"
    } else {
        "finished"
    };
    println!("  (the explorer's embedding and t-SNE {mapping} by the end)");
    Ok(())
}

/// Plays the rollout for `frames` frames, timing each UI pass and render.
fn play(
    h: &mut egui_kittest::Harness<'static, crate::inspector::Inspector>,
    frames: usize,
    what: &str,
) -> anyhow::Result<()> {
    h.key_press(egui::Key::Space);
    let (mut ui, mut render) = (Vec::new(), Vec::new());
    for _ in 0..frames {
        let t = Instant::now();
        h.step();
        ui.push(ms(t.elapsed()));
        let t = Instant::now();
        h.render().map_err(|e| anyhow::anyhow!("rendering: {e}"))?;
        render.push(ms(t.elapsed()));
    }
    h.key_press(egui::Key::Space);
    let r = h.state().rollout.record().map_or(0, |r| r.steps.len());
    println!(
        "{what} ({frames} frames, the episode reached step {r}, cursor {}):",
        h.state().rollout.cursor
    );
    println!("  UI pass:            {}", summary(&mut ui));
    println!("  render (offscreen wgpu): {}", summary(&mut render));
    Ok(())
}

fn tsne_times(args: TsneArgs) -> anyhow::Result<()> {
    let counts: Vec<usize> = args
        .points
        .split(',')
        .map(|s| s.trim().parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("--points: {e}"))?;
    let largest = counts.iter().copied().max().unwrap_or(0);
    let (points, what) = match (&args.ckpt, &args.data) {
        (Some(ckpt), Some(data)) => (
            real_latents(ckpt, data, largest)?,
            "latents of dataset videos and texts",
        ),
        _ => (
            ten_clusters(largest, 32, 0),
            "synthetic points: 10 Gaussian clusters in 32-d",
        ),
    };
    let options = TsneOptions::default();
    println!(
        "t-SNE on {what} (perplexity {}, theta {}); quality: share of each point's {KEPT} nearest neighbours kept in the map",
        options.perplexity, options.theta
    );
    for n in counts {
        anyhow::ensure!(n <= points.len(), "only {} points to map", points.len());
        let points = &points[..n];
        let start = Instant::now();
        let map = tsne(points, options, |_| {})?;
        let seconds = start.elapsed().as_secs_f64();
        let quality = knn_preservation(points, &map, KEPT)?;
        println!(
            "  {n:>6} points: groot {seconds:.2} s ({} epochs), quality {quality:.3}",
            options.epochs
        );
    }
    Ok(())
}

/// Neighbours per point in the map-quality measure.
const KEPT: usize = 10;

fn real_latents(
    ckpt: &std::path::Path,
    data: &std::path::Path,
    n: usize,
) -> anyhow::Result<Vec<Vec<f32>>> {
    let agent = Agent::load(ckpt).map_err(|e| anyhow::anyhow!("--ckpt: {e:#}"))?;
    let dataset = Dataset::open(data).map_err(|e| anyhow::anyhow!("--data: {e:#}"))?;
    let episodes: Vec<usize> = (0..n.div_ceil(2).min(dataset.len())).collect();
    let corpus = Corpus::load_episodes(&dataset, agent.tokenizer(), agent.config(), &episodes)?;
    let bar = crate::progress::bar(episodes.len(), "embedding");
    let points = embed_dataset(&agent, &corpus, &episodes, 32, || bar.inc(1))?;
    bar.finish_and_clear();
    let (videos, texts): (Vec<_>, Vec<_>) = points.into_iter().partition(|p| p.modality == "video");
    // Interleave, so that every prefix holds both modalities.
    Ok(videos
        .into_iter()
        .zip(texts)
        .flat_map(|(v, t)| [v.mu, t.mu])
        .collect())
}

fn ms(d: std::time::Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn summary(times: &mut [f64]) -> String {
    times.sort_by(f64::total_cmp);
    let n = times.len();
    let mean = times.iter().sum::<f64>() / n as f64;
    format!(
        "mean {mean:.2} ms, median {:.2} ms, p95 {:.2} ms, max {:.2} ms",
        times[n / 2],
        times[(n * 95 / 100).min(n - 1)],
        times[n - 1]
    )
}
