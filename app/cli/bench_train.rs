//! `groot bench train`: segments per second of one training step (L_dem + L_lab, backward,
//! the global-norm clip, AdamW) split into forward, backward and optimiser; with `--profile`
//! the CPU time of each phase by kind of operation; with `--peer PYTHON` the PyTorch mirror
//! of the same config (bench/groot2_torch_mirror.py) timed alternately on the same cores.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use burn::optim::GradientsParams;
use burn::tensor::Device;
use clap::Args;
use groot_core::data::Dataset;
use groot_core::data::generate::{GenConfig, generate};
use groot_core::kernels::AdamW;
use groot_core::model::{Config, Groot, WordPieces};
use groot_core::train::{Corpus, Demonstrations, terms};

use super::train::Backend;
use crate::profile::{Profile, sample};

#[derive(Args, Debug)]
pub struct TrainBenchArgs {
    /// Model and training config: a TOML file, or a bundled one by name (assets/configs).
    #[arg(long, default_value = "cpu")]
    config: String,
    /// Timed steps per round (after the warm-up).
    #[arg(long, default_value_t = 20)]
    steps: usize,
    /// Untimed steps first.
    #[arg(long, default_value_t = 3)]
    warmup: usize,
    /// Rounds, alternating groot and the peer when there is one.
    #[arg(long, default_value_t = 2)]
    rounds: usize,
    /// Then profile steps on one thread (and the peer's), by phase and kind of operation.
    #[arg(long)]
    profile: bool,
    /// Symbols listed under each kind of the profile (the frames that decided it).
    #[arg(long, default_value_t = 3)]
    symbols: usize,
    /// A Python with torch: also time the PyTorch mirror of the config, alternately.
    #[arg(long)]
    peer: Option<PathBuf>,
    /// Where to train: burn's Flex backend on every core, or wgpu (with the cargo feature
    /// `wgpu`; on Mesa's lavapipe the number says nothing about a GPU).
    #[arg(long, value_enum, default_value_t = Backend::Cpu)]
    backend: Backend,
}

/// The phases of one step.
const PHASES: [&str; 4] = ["batch", "forward", "backward", "optimiser"];

pub fn run(args: TrainBenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.steps >= 1, "--steps must be at least 1");
    anyhow::ensure!(args.rounds >= 1, "--rounds must be at least 1");
    let (config, config_file) = resolve(&args.config)?;
    let tmp = tempfile::tempdir()?;
    let data = tmp.path().join("data");
    let episodes = GenConfig {
        episodes: 64,
        seed: 1,
        ..GenConfig::default()
    };
    generate(&episodes, &data, false, &|| {})?;
    let tokenizer = WordPieces::load_bundled();
    let corpus = Corpus::load(&Dataset::open(&data)?, &tokenizer, &config.model)?;
    let mut bench = Bench::new(
        config,
        corpus,
        tokenizer.vocab_size(),
        args.backend.device()?,
    );
    let script = mirror_script();
    if args.peer.is_some() {
        anyhow::ensure!(
            script.is_file(),
            "{}: the PyTorch mirror is missing",
            script.display()
        );
    }
    println!(
        "training step of {} ({} segments x {} steps) on {:?}, median of {} steps after {} warm-up, {} rayon threads",
        args.config,
        bench.config.train.batch,
        bench.config.train.segment,
        args.backend,
        args.steps,
        args.warmup,
        rayon::current_num_threads()
    );
    for round in 0..args.rounds {
        let times = bench.round(args.warmup, args.steps, None)?;
        println!(
            "  round {}: groot {}",
            round + 1,
            times.line(bench.config.train.batch)
        );
        if let Some(python) = &args.peer {
            let out = peer(python, &script, &config_file, &args, false)?;
            println!("  round {}: torch {out}", round + 1);
        }
    }
    if args.profile {
        profile(&mut bench, &args, &script, &config_file)?;
    }
    Ok(())
}

/// Profiles `args.steps` steps on one thread, where every sample's stack reaches the
/// operation that asked for it (rayon's workers would hide it), and the peer likewise.
fn profile(
    bench: &mut Bench,
    args: &TrainBenchArgs,
    script: &Path,
    config_file: &Path,
) -> anyhow::Result<()> {
    let mut profiles: Vec<Profile> = PHASES.iter().map(|_| Profile::default()).collect();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    bench.phase_seconds = [0.0; 4];
    let times = pool.install(|| bench.round(1, args.steps, Some(&mut profiles)))?;
    println!(
        "profile of {} steps on one thread: groot {}",
        args.steps,
        times.line(bench.config.train.batch)
    );
    print_profiles(&profiles, &bench.phase_seconds, args.symbols);
    if let Some(python) = &args.peer {
        let out = peer(python, script, config_file, args, true)?;
        println!("  torch.profiler of the mirror on one thread:\n{out}");
    }
    Ok(())
}

/// A config by name or path, and a TOML file of it, its `base` resolved, for the peer.
fn resolve(arg: &str) -> anyhow::Result<(Config, tempfile::TempPath)> {
    let config = Config::resolve(arg, &[])?;
    let mut file = tempfile::Builder::new().suffix(".toml").tempfile()?;
    std::io::Write::write_all(&mut file, config.to_toml().as_bytes())?;
    Ok((config, file.into_temp_path()))
}

fn mirror_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/groot2_torch_mirror.py")
}

/// Runs the PyTorch mirror and returns what it prints: its profile (when asked for) and,
/// last, its summary line.
fn peer(
    python: &Path,
    script: &Path,
    config: &Path,
    args: &TrainBenchArgs,
    profile: bool,
) -> anyhow::Result<String> {
    let mut command = Command::new(python);
    command.arg(script).arg("--config").arg(config).args([
        "--steps",
        &args.steps.to_string(),
        "--warmup",
        &args.warmup.to_string(),
    ]);
    if profile {
        command.args(["--profile", "--threads", "1"]);
    }
    let out = command
        .output()
        .map_err(|e| anyhow::anyhow!("--peer {}: {e}", python.display()))?;
    anyhow::ensure!(
        out.status.success(),
        "--peer {}: the mirror failed: {}",
        python.display(),
        String::from_utf8_lossy(&out.stderr)
            .lines()
            .last()
            .unwrap_or("")
    );
    Ok(String::from_utf8_lossy(&out.stdout).trim_end().to_string())
}

/// A model, its optimiser and the data, stepping as `groot train` does.
struct Bench {
    config: Config,
    corpus: Corpus,
    model: Option<Groot>,
    optimizer: AdamW,
    device: Device,
    step: usize,
    /// Wall seconds spent in each phase while profiling.
    phase_seconds: [f64; 4],
}

/// Milliseconds of each phase of each timed step.
struct Times([Vec<f64>; 4]);

impl Times {
    fn median(&self, phase: usize) -> f64 {
        median(self.0[phase].clone())
    }

    /// Medians of each phase, and segments/s of the model's step (forward + backward +
    /// optimiser, the batch left out as the peer's is) and of the whole step.
    fn line(&self, batch: usize) -> String {
        let model: Vec<f64> = (0..self.0[0].len())
            .map(|s| self.0[1][s] + self.0[2][s] + self.0[3][s])
            .collect();
        let step = median(model);
        let whole = step + self.median(0);
        format!(
            "batch={:.1}ms forward={:.1}ms backward={:.1}ms optimiser={:.1}ms step={step:.1}ms segments/s={:.2} (with the batch {:.2})",
            self.median(0),
            self.median(1),
            self.median(2),
            self.median(3),
            batch as f64 / (step / 1e3),
            batch as f64 / (whole / 1e3),
        )
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

impl Bench {
    fn new(config: Config, corpus: Corpus, vocab: usize, device: Device) -> Self {
        let device = device.autodiff();
        device.seed(config.train.seed);
        let model = Groot::init(&config.model, vocab, &device);
        let optimizer = config.train.optimizer();
        Self {
            config,
            corpus,
            model: Some(model),
            optimizer,
            device,
            step: 0,
            phase_seconds: [0.0; 4],
        }
    }

    fn round(
        &mut self,
        warmup: usize,
        steps: usize,
        mut profiles: Option<&mut Vec<Profile>>,
    ) -> anyhow::Result<Times> {
        for _ in 0..warmup {
            self.one_step(None)?;
        }
        let mut times = Times(Default::default());
        for _ in 0..steps {
            let ms = self.one_step(profiles.as_deref_mut())?;
            for (phase, t) in ms.into_iter().enumerate() {
                times.0[phase].push(t);
            }
        }
        Ok(times)
    }

    /// One training step; milliseconds of each phase.
    fn one_step(&mut self, profiles: Option<&mut Vec<Profile>>) -> anyhow::Result<[f64; 4]> {
        let mut timer = Phases::new(profiles);
        let t = self.config.train.clone();
        let batch = timer.phase(0, || {
            let (segments, labeled, eps) = self.corpus.sample(
                t.seed,
                self.step,
                t.objective,
                t.batch,
                t.segment,
                self.config.model.z_dim,
                t.mirror,
            )?;
            anyhow::Ok(self.corpus.batch(
                segments,
                labeled,
                &eps,
                t.segment,
                &self.config.model,
                &self.device,
            ))
        })??;
        let model = self.model.take().expect("a model between steps");
        let out = timer.phase(1, || terms(&model, &batch, t.objective, &t, self.step))?;
        let grads = timer.phase(2, || {
            GradientsParams::from_grads(out.loss.backward(), &model)
        })?;
        let (next, _) = timer.phase(3, || self.optimizer.step(t.lr, model, grads, t.clip_norm))?;
        self.model = Some(next);
        self.step += 1;
        if timer.profiles.is_some() {
            for (total, ms) in self.phase_seconds.iter_mut().zip(timer.ms) {
                *total += ms / 1e3;
            }
        }
        Ok(timer.ms)
    }
}

/// Times each phase of a step, and samples it when profiling.
struct Phases<'a> {
    profiles: Option<&'a mut Vec<Profile>>,
    ms: [f64; 4],
}

impl<'a> Phases<'a> {
    fn new(profiles: Option<&'a mut Vec<Profile>>) -> Self {
        Self {
            profiles,
            ms: [0.0; 4],
        }
    }

    fn phase<T>(&mut self, phase: usize, work: impl FnOnce() -> T) -> anyhow::Result<T> {
        let start = Instant::now();
        let out = match self.profiles.as_deref_mut() {
            Some(profiles) => sample(&mut profiles[phase], work)?,
            None => work(),
        };
        self.ms[phase] = start.elapsed().as_secs_f64() * 1e3;
        Ok(out)
    }
}

fn print_profiles(profiles: &[Profile], seconds: &[f64; 4], symbols: usize) {
    let total: f64 = seconds.iter().sum();
    println!("profile (wall time of the profiled steps split by each phase's CPU samples):");
    for ((name, profile), &s) in PHASES.iter().zip(profiles).zip(seconds) {
        println!(
            "  {name}: {:.1}% of the step, {} samples",
            100.0 * s / total.max(1e-9),
            profile.samples
        );
        print!("{}", profile.table(symbols));
    }
    let mut overall = Profile::default();
    for p in profiles {
        for (k, n) in &p.kinds {
            *overall.kinds.entry(k).or_default() += n;
        }
        overall.samples += p.samples;
    }
    println!("  whole step, by kind:");
    for (kind, share) in overall.rows() {
        println!("    {:<38} {:>5.1}%", kind, 100.0 * share);
    }
}
