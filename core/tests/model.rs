//! The model and its objectives: closed forms against Monte-Carlo estimates, where gradients
//! flow, causality, stepping through memory, overfitting, and checkpoints.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Distribution, Tensor, TensorData};
use groot_core::data::Dataset;
use groot_core::data::generate::{GenConfig, generate};
use groot_core::env::Frame;
use groot_core::env::tabletop::TabletopConfig;
use groot_core::model::{Agent, Config, Gaussian, Groot, Memory, Objective, WordPieces};
use groot_core::run::{self, Run, TrainState, WEIGHTS_FILE};
use groot_core::train::batch::moved_block;
use groot_core::train::objective::observe;
use groot_core::train::optim::grad_norms;
use groot_core::train::{Corpus, Segment, TrainOptions, terms, train};

fn tiny() -> Config {
    Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/configs/tiny.toml"))
        .unwrap()
}

/// A small 16x16 dataset shared by the tests of this file.
fn dataset() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("data");
        let config = GenConfig {
            episodes: 12,
            label_fraction: 0.5,
            seed: 3,
            tabletop: TabletopConfig {
                width: 16,
                height: 16,
                ..TabletopConfig::default()
            },
            episodes_per_shard: 6,
            ..GenConfig::default()
        };
        generate(&config, &dir, false, &|| {}).unwrap();
        (tmp, dir)
    })
    .1
}

fn corpus(config: &Config) -> Corpus {
    let data = Dataset::open(dataset()).unwrap();
    Corpus::load(&data, &tokenizer(), &config.model).unwrap()
}

fn tokenizer() -> WordPieces {
    WordPieces::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/tokenizer/tokenizer.json"),
    )
    .unwrap()
}

/// burn's CPU random generator is global: tests that initialise models take turns, so that
/// seeded initialisation is reproducible.
fn seeding() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

fn model(config: &Config, device: &Device) -> Groot {
    let _turn = seeding();
    device.seed(7);
    Groot::init(&config.model, tokenizer().vocab_size(), device)
}

/// The summed gradient norms of the parameters under `prefix`.
fn summed(norms: &[(String, f32)], prefix: &str) -> f32 {
    norms
        .iter()
        .filter(|(p, _)| p.starts_with(prefix))
        .map(|(_, n)| n)
        .sum()
}

/// Each parameter's gradient norm under `loss` summed.
fn grad_norms_of(model: &Groot, loss: Tensor<1>) -> Vec<(String, f32)> {
    let grads = loss.sum().backward();
    grad_norms(model, &GradientsParams::from_grads(grads, model))
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.try_into_vec_as::<f32>().unwrap()
}

fn gaussian(mu: &[f32], log_var: &[f32], device: &Device) -> Gaussian {
    let n = mu.len();
    Gaussian {
        mu: Tensor::from_data(TensorData::new(mu.to_vec(), [1, n]), device),
        log_var: Tensor::from_data(TensorData::new(log_var.to_vec(), [1, n]), device),
    }
}

#[test]
fn kl_matches_a_monte_carlo_estimate() {
    let _turn = seeding();
    let device = Device::flex();
    let q = gaussian(&[0.3, -1.0, 2.0], &[-0.5, 0.4, 0.0], &device);
    let p = gaussian(&[-0.2, 0.5, 1.0], &[0.3, -0.2, 0.8], &device);
    let exact = values(q.kl(&p))[0];
    let n = 200_000;
    let eps = Tensor::<2>::random([n, 3], Distribution::Normal(0.0, 1.0), &device);
    let wide = |g: &Gaussian| Gaussian {
        mu: g.mu.clone().expand([n, 3]),
        log_var: g.log_var.clone().expand([n, 3]),
    };
    let (q, p) = (wide(&q), wide(&p));
    let z = q.sample(eps);
    let estimate = values((q.log_prob(z.clone()) - p.log_prob(z)).mean())[0];
    assert!(
        (exact - estimate).abs() < 0.02,
        "closed form {exact}, Monte Carlo {estimate}"
    );
    assert!(
        exact > 0.5,
        "the two Gaussians differ, so KL is well above 0: {exact}"
    );
}

#[test]
fn alignment_term_matches_a_monte_carlo_estimate() {
    let _turn = seeding();
    let device = Device::flex();
    let video = gaussian(&[0.1, 0.7, -0.4], &[0.2, -0.6, 0.5], &device);
    let label = gaussian(&[-0.5, 0.2, 0.3], &[-1.0, 0.1, -0.3], &device);
    let exact = values(video.expected_nll(&label))[0];
    let n = 200_000;
    let z = Gaussian {
        mu: label.mu.clone().expand([n, 3]),
        log_var: label.log_var.clone().expand([n, 3]),
    }
    .sample(Tensor::random(
        [n, 3],
        Distribution::Normal(0.0, 1.0),
        &device,
    ));
    let wide = Gaussian {
        mu: video.mu.clone().expand([n, 3]),
        log_var: video.log_var.clone().expand([n, 3]),
    };
    let estimate = -values(wide.log_prob(z).mean())[0];
    assert!(
        (exact - estimate).abs() < 0.02,
        "closed form {exact}, Monte Carlo {estimate}"
    );
}

/// A batch of fixed segments: the first `labeled` train through their label.
fn batch(
    config: &Config,
    corpus: &Corpus,
    labeled: usize,
    device: &Device,
) -> groot_core::train::Batch {
    let time = config.train.segment;
    let segments: Vec<Segment> = (0..config.train.batch)
        .map(|b| {
            let episode = b * 3 % corpus.len();
            let len = corpus.episode(episode).length().min(time);
            Segment {
                episode,
                start: 0,
                len,
                mirror: false,
            }
        })
        .collect();
    let eps = vec![0.5; config.train.batch * config.model.z_dim];
    corpus.batch(segments, labeled, &eps, time, &config.model, device)
}

#[test]
fn alignment_gradients_reach_the_video_encoder_and_not_the_text_branch() {
    let config = tiny();
    let device = Device::flex().autodiff();
    let model = model(&config, &device);
    let corpus = corpus(&config);
    let batch = batch(&config, &corpus, 2, &device);
    let out = terms(&model, &batch, Objective::Full, &config.train, 0);
    let norms = grad_norms_of(&model, out.align_nll.unwrap());
    let total = |prefix: &str| summed(&norms, prefix);
    assert!(
        total("backbone") > 0.0,
        "the video path is trained: {norms:?}"
    );
    assert!(
        total("encoder") > 0.0,
        "the shared encoder is trained through the video"
    );
    assert_eq!(
        total("text"),
        0.0,
        "sg[e(z|w)]: no gradient into the text transformer"
    );

    // The BC of the same labeled segments does train the text branch.
    let out = terms(&model, &batch, Objective::Full, &config.train, 0);
    let norms = grad_norms_of(&model, out.bc);
    assert!(norms.iter().any(|(p, n)| p.starts_with("text") && *n > 0.0));
}

fn frames(config: &Config, corpus: &Corpus, episode: usize, count: usize) -> Vec<Frame> {
    let e = corpus.episode(episode);
    assert!(e.length() + 1 >= count, "episode {episode} is too short");
    let _ = config;
    (0..count).map(|t| e.frame(t)).collect()
}

fn agent(config: &Config, model: Groot) -> Agent {
    Agent::new(model, config.model.clone(), tokenizer(), Device::flex())
}

/// Lanes (evaluation's batched step) give each episode the distributions it gets stepping
/// alone, through the decoder memory and after lanes are dropped, for the tiny config
/// (memory 6) and the conv stem.
#[test]
fn lanes_step_each_episode_as_it_steps_alone() {
    let mut conv = tiny();
    conv.model.stem = groot_core::model::Stem::Conv;
    conv.model.memory = 0;
    for config in [tiny(), conv] {
        let device = Device::flex();
        let corpus = corpus(&config);
        let agent = agent(&config, model(&config, &device));
        let z_dim = config.model.z_dim;
        let zs: Vec<Vec<f32>> = (0..3)
            .map(|l| {
                (0..z_dim)
                    .map(|i| ((i * 7 + l * 3) % 5) as f32 * 0.3 - 0.6)
                    .collect()
            })
            .collect();
        let videos: Vec<Vec<Frame>> = (0..3).map(|l| frames(&config, &corpus, l, 9)).collect();
        let mut lanes = agent.lanes(&zs).unwrap();
        let mut alone: Vec<Agent> = (0..3).map(|_| agent.clone()).collect();
        for (a, z) in alone.iter_mut().zip(&zs) {
            a.reset(z).unwrap();
        }
        let mut running = vec![0usize, 1, 2];
        for t in 0..8 {
            if t == 4 {
                running = vec![0, 2];
                lanes.keep(&[0, 2]);
            }
            let observations: Vec<&Frame> = running.iter().map(|&l| &videos[l][t]).collect();
            let batched = lanes.step(&observations).unwrap();
            for (&l, got) in running.iter().zip(&batched) {
                let want = alone[l].step(&videos[l][t]).unwrap();
                for a in 0..2 {
                    for (x, y) in got.log_probs[a].iter().zip(&want.log_probs[a]) {
                        assert!((x - y).abs() < 1e-4, "lane {l} step {t}: {x} vs {y}");
                    }
                }
            }
        }
        assert_eq!(lanes.len(), 2);
    }
}

#[test]
fn prior_ignores_frames_after_the_first() {
    let config = tiny();
    let corpus = corpus(&config);
    let agent = agent(&config, model(&config, &Device::flex()));
    let a = frames(&config, &corpus, 0, 8);
    let mut b = a.clone();
    for f in &mut b[1..] {
        *f = corpus.episode(1).frame(3);
    }
    assert_eq!(
        agent.encode_prior(&a[0]).unwrap(),
        agent.encode_prior(&b[0]).unwrap()
    );
    let (pa, pb) = (
        agent.encode_video(&a).unwrap(),
        agent.encode_video(&b).unwrap(),
    );
    assert_ne!(pa.mu, pb.mu, "the posterior does see the later frames");
}

/// Log-probabilities of the full causal forward over `frames`.
fn full_forward(agent: &Agent, z: &[f32], frames: &[Frame]) -> Vec<f32> {
    let refs: Vec<&Frame> = frames.iter().collect();
    let tokens = agent.model().observe(agent.patches(&refs).unwrap());
    let z = Tensor::from_data(TensorData::new(z.to_vec(), [1, z.len()]), &Device::flex());
    values(agent.model().policy(z, tokens, &Memory::default()).0)
}

#[test]
fn decoder_is_causal() {
    let config = tiny();
    let corpus = corpus(&config);
    let agent = agent(&config, model(&config, &Device::flex()));
    let z = vec![0.3; config.model.z_dim];
    let a = frames(&config, &corpus, 0, 8);
    let mut b = a.clone();
    b[5] = corpus.episode(2).frame(4);
    let (la, lb) = (full_forward(&agent, &z, &a), full_forward(&agent, &z, &b));
    let per_step = la.len() / 8;
    assert_eq!(
        la[..5 * per_step],
        lb[..5 * per_step],
        "steps before 5 do not see frame 5"
    );
    assert_ne!(
        la[5 * per_step..6 * per_step],
        lb[5 * per_step..6 * per_step]
    );
}

#[test]
fn stepping_through_memory_matches_the_full_causal_forward() {
    let config = tiny();
    let corpus = corpus(&config);
    let mut agent = agent(&config, model(&config, &Device::flex()));
    // Longer than the memory, so the window slides.
    let count = config.model.memory * 2 + 3;
    let episode = (0..corpus.len())
        .find(|&e| corpus.episode(e).length() + 1 >= count)
        .unwrap();
    let video = frames(&config, &corpus, episode, count);
    let z = agent
        .encode_text("push the red moon to the left")
        .unwrap()
        .mu;
    let full = full_forward(&agent, &z, &video);
    agent.reset(&z).unwrap();
    let mut stepped = Vec::new();
    for f in &video {
        let d = agent.step(f).unwrap();
        for axis in d.log_probs {
            stepped.extend(axis);
        }
    }
    let worst = full
        .iter()
        .zip(&stepped)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert_eq!(full.len(), stepped.len());
    assert!(
        worst < 1e-4,
        "stepping differs from the full forward by {worst}"
    );
}

#[test]
fn a_tiny_model_overfits_a_handful_of_segments() {
    let config = tiny();
    let device = Device::flex().autodiff();
    let mut model = model(&config, &device);
    let corpus = corpus(&config);
    let batch = batch(&config, &corpus, 2, &device);
    let steps: usize = batch.segments.iter().map(|s| s.len).sum();
    let mut optimizer = config.train.optimizer();
    let mut bc = f32::INFINITY;
    let first = values(terms(&model, &batch, Objective::Full, &config.train, 0).bc)
        .iter()
        .sum::<f32>()
        / steps as f32;
    for _ in 0..800 {
        let out = terms(&model, &batch, Objective::Full, &config.train, 0);
        bc = values(out.bc.clone()).iter().sum::<f32>() / steps as f32;
        let grads = GradientsParams::from_grads(out.loss.backward(), &model);
        model = optimizer.step(1e-3, model, grads, f32::INFINITY).0;
    }
    assert!(
        first > 3.0,
        "an untrained model is near uniform over 11 bins per axis: {first}"
    );
    assert!(bc < 0.1, "BC per step after 800 steps: {bc} nats");
}

#[test]
fn parameter_ids_are_distinct_and_stable_across_builds() {
    let config = tiny();
    let ids = |m: &Groot| {
        let mut v = Vec::new();
        struct Ids<'a>(&'a mut Vec<u64>);
        impl burn::module::ModuleVisitor for Ids<'_> {
            fn visit_float<const D: usize>(&mut self, p: &burn::module::Param<Tensor<D>>) {
                self.0.push(p.id.val());
            }
        }
        m.visit(&mut Ids(&mut v));
        v
    };
    let a = ids(&model(&config, &Device::flex()));
    let b = ids(&model(&config, &Device::flex()));
    let mut unique = a.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), a.len(), "every parameter has its own id");
    assert_eq!(
        a, b,
        "optimiser state keyed by id finds its parameter in a new process"
    );
}

fn train_options(out: &Path, steps: usize, resume: bool) -> TrainOptions {
    TrainOptions {
        data: dataset().to_path_buf(),
        config: Some(tiny()),
        out: out.to_path_buf(),
        steps,
        resume,
        init: None,
        device: Device::flex(),
    }
}

#[test]
fn a_run_started_from_another_runs_weights_begins_where_that_run_ended() {
    let _turn = seeding();
    let tmp = tempfile::tempdir().unwrap();
    let (first, fresh, from) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("c"),
    );
    let mut trained = Vec::new();
    train(&train_options(&first, 10, false), |m| trained.push(m.loss)).unwrap();
    let mut fresh_loss = Vec::new();
    train(&train_options(&fresh, 1, false), |m| {
        fresh_loss.push(m.loss)
    })
    .unwrap();
    let mut options = train_options(&from, 1, false);
    options.init = Some(first.clone());
    let mut init_loss = Vec::new();
    train(&options, |m| init_loss.push(m.loss)).unwrap();
    // Step 0 of both new runs sees the same batch: from a's weights it scores like a's last
    // steps, not like a fresh initialisation.
    assert_eq!(
        fresh_loss[0], trained[0],
        "a fresh run repeats a's first step"
    );
    assert!(
        init_loss[0] < 0.8 * fresh_loss[0],
        "from a's weights {} against fresh {} (a ended at {})",
        init_loss[0],
        fresh_loss[0],
        trained[9]
    );
}

#[test]
fn the_prior_a_model_is_read_against_is_the_one_its_objective_trains_its_kl_to() {
    let config = tiny();
    let device = Device::flex().autodiff();
    let corpus = corpus(&config);
    let batch = batch(&config, &corpus, 0, &device);
    let objectives = [
        Objective::Full,
        Objective::NoLLab,
        Objective::NoLDem,
        Objective::SelfSupervised,
        Objective::LanguageOnly,
        Objective::Unconditioned,
    ];
    for objective in objectives {
        let model = model(&config, &device).with_prior_of(objective);
        let (_, video, valid) = observe(&model, &batch);
        let prior = model.prior(video.clone());
        let read = values(model.posterior(video, valid).kl(&prior));
        let trained = terms(&model, &batch, objective, &config.train, 0).kl;
        for (a, b) in trained.map(values).unwrap_or_default().iter().zip(&read) {
            assert!(
                (a - b).abs() <= 1e-4 * a.abs().max(1.0),
                "{objective:?}: {a} vs {b}"
            );
        }
        let standard = values(prior.mu).iter().all(|m| *m == 0.0);
        let learned = matches!(objective, Objective::Full | Objective::NoLLab);
        assert_eq!(standard, !learned, "{objective:?}");
    }
}

#[test]
fn a_self_supervised_run_loads_with_the_standard_normal_as_its_prior() {
    let _turn = seeding();
    let tmp = tempfile::tempdir().unwrap();
    let corpus = corpus(&tiny());
    let first = frames(&tiny(), &corpus, 0, 1).remove(0);
    for objective in [Objective::Full, Objective::SelfSupervised] {
        let run = tmp.path().join(format!("{objective:?}"));
        let mut options = train_options(&run, 2, false);
        options.config.as_mut().unwrap().train.objective = objective;
        train(&options, |_| {}).unwrap();
        let prior = Agent::load(&run).unwrap().encode_prior(&first).unwrap();
        let standard = prior.mu.iter().chain(&prior.log_var).all(|v| *v == 0.0);
        assert_eq!(
            standard,
            objective == Objective::SelfSupervised,
            "{objective:?}"
        );
    }
}

#[test]
fn a_resumed_run_continues_the_same_loss_curve() {
    let _turn = seeding();
    let tmp = tempfile::tempdir().unwrap();
    let straight = tmp.path().join("straight");
    let mut expected = Vec::new();
    train(&train_options(&straight, 10, false), |m| {
        expected.push(m.loss)
    })
    .unwrap();

    let split = tmp.path().join("split");
    let mut got = Vec::new();
    // checkpoint_every is 5: stopping at 7 leaves a checkpoint at 5 and metrics up to 7.
    train(&train_options(&split, 7, false), |m| got.push(m.loss)).unwrap();
    let state = run::read_state(&split.join("checkpoint")).unwrap();
    assert_eq!(state.step, 7);
    std::fs::remove_dir_all(split.join("checkpoint")).unwrap();
    // Put back the step-5 checkpoint by retraining 5 steps elsewhere (as if killed at 7).
    let five = tmp.path().join("five");
    train(&train_options(&five, 5, false), |_| {}).unwrap();
    std::fs::rename(five.join("checkpoint"), split.join("checkpoint")).unwrap();
    got.truncate(5);
    train(&train_options(&split, 10, true), |m| got.push(m.loss)).unwrap();
    assert_eq!(got, expected, "the resumed curve is the uninterrupted one");
    let logged = groot_core::train::run::read_metrics(&split).unwrap();
    let steps: Vec<usize> = logged.iter().map(|m| m.step).collect();
    assert_eq!(
        steps,
        (0..10).collect::<Vec<_>>(),
        "metrics.jsonl is cut back and continued"
    );
}

#[test]
fn a_saved_and_loaded_checkpoint_gives_identical_outputs() {
    // Held to the end: loading a run initialises a model first, which draws from burn's
    // global generator and would race a seeded run in another test.
    let turn = seeding();
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    train(&train_options(&run, 3, false), |_| {}).unwrap();
    let corpus = corpus(&tiny());
    let video = frames(&tiny(), &corpus, 0, 6);
    let mut a = Agent::load(&run).unwrap();
    let mut b = Agent::load(&run).unwrap();
    let z = a.encode_video(&video).unwrap();
    assert_eq!(z, b.encode_video(&video).unwrap());
    a.reset(&z.mu).unwrap();
    b.reset(&z.mu).unwrap();
    for f in &video {
        assert_eq!(a.step(f).unwrap(), b.step(f).unwrap());
    }
    drop(turn); // model() takes its own turn
    // And the loaded weights are the trained ones, not a fresh initialisation.
    let fresh = agent(&tiny(), model(&tiny(), &Device::flex()));
    assert_ne!(fresh.encode_video(&video).unwrap(), z);
}

fn error(result: anyhow::Result<impl Sized>) -> String {
    match result {
        Ok(_) => panic!("expected an error"),
        Err(e) => format!("{e:#}"),
    }
}

#[test]
fn bad_checkpoints_give_a_clear_error() {
    let _turn = seeding();
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    train(&train_options(&run, 1, false), |_| {}).unwrap();
    let weights = run.join("checkpoint").join(WEIGHTS_FILE);

    let missing = tmp.path().join("nothing");
    assert!(error(Agent::load(&missing)).contains("no such run directory"));

    // A config that disagrees with the weights.
    let other = tmp.path().join("other");
    std::fs::create_dir(&other).unwrap();
    for f in ["tokenizer.json", "checkpoint"] {
        std::process::Command::new("cp")
            .arg("-r")
            .arg(run.join(f))
            .arg(&other)
            .status()
            .unwrap();
    }
    let mut config = tiny();
    config.model.d_model = 48;
    std::fs::write(other.join("config.toml"), config.to_toml()).unwrap();
    let e = error(Agent::load(&other));
    assert!(e.contains("disagree"), "{e}");
    // One far larger than the weights is refused from the file's header, before it is built.
    config.model.d_model = 1024;
    std::fs::write(other.join("config.toml"), config.to_toml()).unwrap();
    let e = error(Agent::load(&other));
    assert!(e.contains("disagree") && e.contains("they hold"), "{e}");

    // A truncated weights file.
    let bytes = std::fs::read(&weights).unwrap();
    std::fs::write(&weights, &bytes[..bytes.len() / 2]).unwrap();
    let e = error(Agent::load(&run));
    assert!(e.contains("model.safetensors"), "{e}");

    // No weights at all.
    std::fs::remove_file(&weights).unwrap();
    let e = error(Run::open(&run).unwrap().load_model(&Device::flex()));
    assert!(e.contains("missing weights"), "{e}");
    let _ = TrainState::default();
}

#[test]
fn resuming_from_an_unreadable_or_missing_optimiser_state_is_a_clear_error() {
    let _turn = seeding();
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    train(&train_options(&run, 1, false), |_| {}).unwrap();
    let ckpt = run.join("checkpoint");
    let state = ckpt.join("optimizer.safetensors");
    assert!(state.is_file());
    std::fs::write(&state, b"truncated").unwrap();
    let e = error(train(&train_options(&run, 2, true), |_| {}));
    assert!(
        e.contains("optimizer.safetensors") && e.contains("not an AdamW state"),
        "{e}"
    );
    std::fs::remove_file(&state).unwrap();
    let e = error(train(&train_options(&run, 2, true), |_| {}));
    assert!(
        e.contains("missing optimiser state") && e.contains("--init"),
        "{e}"
    );
}

#[test]
fn the_training_posterior_sees_what_encode_video_sees_of_the_whole_episode() {
    training_posterior_matches_encode_video(tiny());
}

#[test]
fn with_the_conv_stem_and_spatial_video_tokens_training_and_evaluation_agree() {
    let mut config = tiny();
    config.model.stem = groot_core::model::Stem::Conv;
    config.model.spatial_video = true;
    config.check().unwrap();
    training_posterior_matches_encode_video(config);
}

/// The optimised training step (the conv stem as im2col + matmul with its own backward)
/// against the plain burn version (burn's conv2d): the same loss, the same gradient of every
/// parameter within 1e-4 of its norm.
#[test]
fn the_optimised_step_gives_the_plain_burn_loss_and_gradients() {
    let mut config = tiny();
    config.model.stem = groot_core::model::Stem::Conv;
    config.check().unwrap();
    let device = Device::flex().autodiff();
    let model = model(&config, &device);
    let corpus = corpus(&config);
    let step = |plain: bool| {
        let run = || {
            let batch = batch(&config, &corpus, 2, &device);
            let out = terms(&model, &batch, Objective::Full, &config.train, 1000);
            let loss = out.loss.clone().into_scalar::<f32>();
            (loss, grad_norms_of(&model, out.loss))
        };
        if plain {
            groot_core::kernels::conv::with_plain_burn(run)
        } else {
            run()
        }
    };
    let (ours, plain) = (step(false), step(true));
    assert!(
        (ours.0 - plain.0).abs() <= 1e-4 * plain.0.abs(),
        "{} vs {}",
        ours.0,
        plain.0
    );
    assert_eq!(ours.1.len(), plain.1.len());
    assert!(
        ours.1
            .iter()
            .any(|(p, n)| p.starts_with("backbone.conv") && *n > 0.0)
    );
    for ((name, a), (_, b)) in ours.1.iter().zip(&plain.1) {
        assert!((a - b).abs() <= 1e-4 * b.max(1e-3), "{name}: {a} vs {b}");
    }
}

fn training_posterior_matches_encode_video(config: Config) {
    assert!(config.model.posterior_frames > 0);
    let device = Device::flex();
    let corpus = corpus(&config);
    let agent = agent(&config, model(&config, &device));
    let episode = (0..corpus.len())
        .find(|&e| corpus.episode(e).length() > config.train.segment + 4)
        .unwrap();
    // A segment from the middle: the posterior still sees the whole episode.
    let segments = vec![Segment {
        episode,
        start: 3,
        len: config.train.segment,
        mirror: false,
    }];
    let eps = vec![0.0; config.model.z_dim];
    let time = config.train.segment;
    let batch = corpus.batch(segments, 0, &eps, time, &config.model, &device);
    let (_, video, valid) = groot_core::train::objective::observe(agent.model(), &batch);
    assert_eq!(video.dims()[1], config.model.posterior_frames);
    let trained = values(agent.model().posterior(video, valid).mu);
    let e = corpus.episode(episode);
    let whole: Vec<Frame> = (0..=e.length()).map(|t| e.frame(t)).collect();
    let evaluated = agent.encode_video(&whole).unwrap().mu;
    let worst = trained
        .iter()
        .zip(&evaluated)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst < 1e-5,
        "training and evaluation posteriors differ by {worst}"
    );
    // And it depends on the last frame, which a training window alone would not show it.
    let mut changed = whole.clone();
    *changed.last_mut().unwrap() = corpus.episode((episode + 1) % corpus.len()).frame(0);
    assert_ne!(agent.encode_video(&changed).unwrap().mu, evaluated);
}

#[test]
fn without_memory_each_step_sees_only_its_own_frame() {
    let mut config = tiny();
    config.model.memory = 0;
    config.check().unwrap();
    let corpus = corpus(&config);
    let mut agent = agent(&config, model(&config, &Device::flex()));
    let z = vec![0.3; config.model.z_dim];
    let a = frames(&config, &corpus, 0, 8);
    let mut b = a.clone();
    b[3] = corpus.episode(2).frame(4);
    let (la, lb) = (full_forward(&agent, &z, &a), full_forward(&agent, &z, &b));
    let per_step = la.len() / 8;
    assert_ne!(
        la[3 * per_step..4 * per_step],
        lb[3 * per_step..4 * per_step]
    );
    assert_eq!(
        la[4 * per_step..],
        lb[4 * per_step..],
        "later steps do not see frame 3"
    );
    agent.reset(&z).unwrap();
    let mut stepped = Vec::new();
    for f in &a {
        stepped.extend(agent.step(f).unwrap().log_probs.into_iter().flatten());
    }
    let worst = la
        .iter()
        .zip(&stepped)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst < 1e-4,
        "stepping differs from the full forward by {worst}"
    );
}

/// Steps 1 and 2 of episode 0 as one plain and one mirrored segment.
fn plain_and_mirrored(config: &Config, corpus: &Corpus) -> groot_core::train::Batch {
    let segment = |mirror| Segment {
        episode: 0,
        start: 1,
        len: 2,
        mirror,
    };
    let eps = vec![0.0; 2 * config.model.z_dim];
    let segments = vec![segment(false), segment(true)];
    corpus.batch(segments, 0, &eps, 2, &config.model, &Device::flex())
}

#[test]
fn state_targets_are_normalised_board_positions_that_mirror_with_the_segment() {
    let mut config = tiny();
    config.model.state_targets = 18;
    let corpus = corpus(&config);
    let batch = plain_and_mirrored(&config, &corpus);
    let t = values(batch.state_targets.unwrap()); // [2 segments * 2 steps, 18]
    assert_eq!(t.len(), 4 * 18);
    let s = corpus.episode(0).state(1).unwrap();
    assert!((t[0] - (s.effector.x - 0.375) / 0.225).abs() < 1e-6);
    assert!((t[1] - s.effector.y / 0.3048).abs() < 1e-6);
    let b = s.blocks[7].position;
    assert!((t[16] - (b.x - 0.375) / 0.225).abs() < 1e-6);
    assert!((t[17] - b.y / 0.3048).abs() < 1e-6);
    // The mirrored segment's first step: x kept, y negated.
    let m = &t[2 * 18..3 * 18];
    assert!(
        m.iter()
            .zip(&t[..18])
            .enumerate()
            .all(|(k, (a, b))| if k % 2 == 0 { a == b } else { *a == -b })
    );
    // A head sized for another table is refused when the corpus loads.
    config.model.state_targets = 10;
    let data = Dataset::open(dataset()).unwrap();
    let err = match Corpus::load(&data, &tokenizer(), &config.model) {
        Ok(_) => panic!("a 10-output state head loaded on an eight-block dataset"),
        Err(e) => e.to_string(),
    };
    assert!(
        err.contains("state_targets is 10") && err.contains("18"),
        "{err}"
    );
}

#[test]
fn the_state_loss_trains_the_backbone_and_its_head() {
    let mut config = tiny();
    config.model.state_targets = 18;
    let device = Device::flex().autodiff();
    let model = model(&config, &device);
    let corpus = corpus(&config);
    let batch = batch(&config, &corpus, 2, &device);
    let out = terms(&model, &batch, Objective::Full, &config.train, 0);
    let norms = grad_norms_of(&model, out.state.unwrap());
    let total = |prefix: &str| summed(&norms, prefix);
    assert!(
        total("backbone") > 0.0 && total("state_head") > 0.0,
        "{norms:?}"
    );
    assert_eq!(
        total("decoder"),
        0.0,
        "the state head reads frames, not the policy"
    );
}

/// The board coordinates the state and goal targets use.
fn board(p: rapier2d::glamx::Vec2) -> [f32; 2] {
    [(p.x - 0.375) / 0.225, p.y / 0.3048]
}

#[test]
fn the_moved_block_is_the_one_each_solved_episode_was_asked_to_move() {
    use groot_core::env::tabletop::blocks::Block;
    use groot_core::env::tabletop::tasks::Objective as _;
    let data = Dataset::open(dataset()).unwrap();
    let mut solved = 0;
    for i in 0..data.len() {
        let e = data.episode(i).unwrap();
        if !e.record.success {
            continue;
        }
        solved += 1;
        let end = e.state(e.length()).unwrap();
        let asked = Block::ALL
            .iter()
            .position(|b| *b == e.record.task.moved_block());
        assert_eq!(
            moved_block(&e, &end),
            asked,
            "episode {i}: {}",
            e.record.instruction
        );
    }
    assert!(
        solved >= 6,
        "only {solved} of the test episodes were solved"
    );
}

#[test]
fn goal_targets_are_the_moved_block_now_and_at_the_end_and_mirror_with_the_segment() {
    let mut config = tiny();
    config.model.goal_head = true;
    let corpus = corpus(&config);
    let batch = plain_and_mirrored(&config, &corpus);
    let t = values(batch.goal_targets.unwrap()); // [2 segments * 2 steps, 4]
    assert_eq!(t.len(), 4 * 4);
    let e = corpus.episode(0);
    let end = e.state(e.length()).unwrap();
    let b = moved_block(e, &end).unwrap();
    let close = |a: &[f32], b: [f32; 2]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
    for step in 0..2 {
        let now = board(e.state(1 + step).unwrap().blocks[b].position);
        assert!(close(&t[4 * step..4 * step + 2], now), "step {step}: {t:?}");
        assert!(close(
            &t[4 * step + 2..4 * step + 4],
            board(end.blocks[b].position)
        ));
    }
    assert_ne!(t[0..2], t[4..6], "the block moves between the two steps");
    // The mirrored segment: x kept, y negated.
    let m = &t[8..];
    assert!(
        m.iter()
            .zip(&t[..8])
            .enumerate()
            .all(|(k, (a, b))| if k % 2 == 0 { a == b } else { *a == -b })
    );
}

#[test]
fn the_goal_loss_trains_the_policy_and_both_encoders_through_z() {
    let mut config = tiny();
    config.model.goal_head = true;
    config.model.separate_text_encoder = true;
    let device = Device::flex().autodiff();
    let model = model(&config, &device);
    let corpus = corpus(&config);
    let batch = batch(&config, &corpus, 2, &device);
    let out = terms(&model, &batch, Objective::Full, &config.train, 0);
    let goal = out.goal.clone().unwrap();
    assert!(
        values(goal.clone())
            .iter()
            .all(|g| g.is_finite() && *g > 0.0)
    );
    let norms = grad_norms_of(&model, goal);
    let total = |prefix: &str| summed(&norms, prefix);
    for part in [
        "goal_head",
        "decoder",
        "pre_fusion",
        "backbone",
        "encoder",
        "text_encoder",
    ] {
        assert!(
            total(part) > 0.0,
            "no goal gradient reaches {part}: {norms:?}"
        );
    }
    assert_eq!(
        total("action_head"),
        0.0,
        "the goal head does not read the action head"
    );
    // Its weight scales its share of the loss.
    let mut heavier = config.train.clone();
    heavier.goal_weight = 3.0;
    let loss = |train| values(terms(&model, &batch, Objective::Full, train, 0).loss)[0];
    let per_segment = values(out.goal.unwrap()).iter().sum::<f32>() / config.train.batch as f32;
    let gained = loss(&heavier) - loss(&config.train);
    let expected = (3.0 - config.train.goal_weight) * per_segment;
    assert!(
        (gained - expected).abs() < 1e-3 * expected.abs().max(1.0),
        "goal_weight 3 added {gained}, expected {expected}"
    );
}

#[test]
fn the_block_loss_names_each_segments_moved_block_and_trains_only_the_encoders() {
    let mut config = tiny();
    config.model.block_head = true;
    config.model.separate_text_encoder = true;
    let device = Device::flex().autodiff();
    let model = model(&config, &device);
    let corpus = corpus(&config);
    let batch = batch(&config, &corpus, 2, &device);
    let targets: Vec<i64> = batch
        .moved_blocks
        .clone()
        .unwrap()
        .into_data()
        .convert::<i64>()
        .try_to_vec::<i64>()
        .unwrap();
    for (k, s) in batch.segments.iter().enumerate() {
        let e = corpus.episode(s.episode);
        let end = e.state(e.length()).unwrap();
        assert_eq!(
            targets[k],
            moved_block(e, &end).unwrap() as i64,
            "segment {k}"
        );
    }
    let out = terms(&model, &batch, Objective::Full, &config.train, 0);
    let block = out.block.clone().unwrap();
    // Cross-entropy of an 8-way head near its initialisation: about ln 8 per segment.
    let nll = values(block.clone());
    assert!(
        nll.iter().all(|b| b.is_finite() && *b > 0.5 && *b < 5.0),
        "{nll:?}"
    );
    let norms = grad_norms_of(&model, block);
    let total = |prefix: &str| summed(&norms, prefix);
    for part in ["block_head", "encoder", "text_encoder", "backbone"] {
        assert!(
            total(part) > 0.0,
            "no block gradient reaches {part}: {norms:?}"
        );
    }
    for part in ["decoder", "action_head", "pre_fusion"] {
        assert_eq!(
            total(part),
            0.0,
            "the block head reads z, not the policy ({part})"
        );
    }
    let mut heavier = config.train.clone();
    heavier.block_weight = 3.0;
    let loss = |train| values(terms(&model, &batch, Objective::Full, train, 0).loss)[0];
    let per_segment = nll.iter().sum::<f32>() / config.train.batch as f32;
    let gained = loss(&heavier) - loss(&config.train);
    let expected = (3.0 - config.train.block_weight) * per_segment;
    assert!(
        (gained - expected).abs() < 1e-3 * expected.abs().max(1.0),
        "block_weight 3 added {gained}, expected {expected}"
    );
}

#[test]
fn beta1_and_beta2_ramp_in_over_the_warm_up() {
    let mut config = tiny();
    config.train.beta_warmup = 10;
    let device = Device::flex();
    let model = model(&config, &device);
    let corpus = corpus(&config);
    let batch = batch(&config, &corpus, 2, &device);
    let n = config.train.batch as f32;
    let sum = |t: Option<Tensor<1>>| values(t.unwrap()).iter().sum::<f32>();
    for (step, share) in [(0, 0.0), (5, 0.5), (10, 1.0), (1000, 1.0)] {
        let out = terms(&model, &batch, Objective::Full, &config.train, step);
        let (bc, kl, align) = (sum(Some(out.bc)), sum(out.kl), sum(out.align_nll));
        assert!(kl > 0.0 && align > 0.0);
        let t = &config.train;
        let expected = (bc + share * (t.beta1 * kl + t.beta2 * align)) / n;
        let loss = values(out.loss)[0];
        assert!(
            (loss - expected).abs() < 1e-4 * expected.abs(),
            "step {step}: loss {loss}, expected {expected}"
        );
    }
}

#[test]
fn log_var_init_starts_every_gaussian_near_that_log_variance() {
    let mut config = tiny();
    let device = Device::flex();
    let corpus = corpus(&config);
    for init in [0.0f32, -6.0] {
        config.model.log_var_init = init;
        let agent = agent(&config, model(&config, &device));
        let video = frames(&config, &corpus, 0, 5);
        let log_var = agent.encode_video(&video).unwrap().log_var;
        let mean = log_var.iter().sum::<f32>() / log_var.len() as f32;
        assert!(
            (mean - init).abs() < 0.5,
            "init {init}: mean log-variance {mean}"
        );
    }
}

#[test]
fn behaviour_cloning_of_unlabeled_segments_trains_the_posterior_through_z() {
    let config = tiny();
    let device = Device::flex().autodiff();
    let model = model(&config, &device);
    let corpus = corpus(&config);
    let batch = batch(&config, &corpus, 0, &device);
    let out = terms(&model, &batch, Objective::Full, &config.train, 0);
    let norms = grad_norms_of(&model, out.bc);
    let total = |prefix: &str| summed(&norms, prefix);
    assert!(
        total("encoder") > 0.0,
        "BC reaches the encoder through z: {norms:?}"
    );
    assert!(
        total("pre_fusion.query") > 0.0,
        "z reaches the policy: {norms:?}"
    );
    assert_eq!(total("text"), 0.0, "no sentence is used without labels");
}

#[test]
fn free_bits_charge_only_the_kl_above_them() {
    let mut config = tiny();
    let device = Device::flex();
    let model = model(&config, &device);
    let corpus = corpus(&config);
    let batch = batch(&config, &corpus, 2, &device);
    let n = config.train.batch as f32;
    let plain = terms(&model, &batch, Objective::Full, &config.train, 0);
    let kl = values(plain.kl.unwrap());
    // Free bits between the smallest and largest KL: some segments pay, some do not.
    let mut sorted = kl.clone();
    sorted.sort_by(f32::total_cmp);
    let free = (sorted[0] + sorted[sorted.len() - 1]) / 2.0;
    assert!(
        sorted[0] < free && free < sorted[sorted.len() - 1],
        "{kl:?}"
    );
    config.train.free_bits = free;
    let granted = terms(&model, &batch, Objective::Full, &config.train, 0);
    let extra: f32 = kl.iter().map(|&k| k.max(free) - k).sum();
    let expected = values(plain.loss)[0] + config.train.beta1 * extra / n;
    let loss = values(granted.loss)[0];
    assert!(
        (loss - expected).abs() < 1e-4 * expected.abs(),
        "loss {loss}, expected {expected}"
    );
    assert_eq!(
        values(granted.kl.unwrap()),
        kl,
        "the logged KL stays the KL"
    );
}

#[test]
fn film_starts_as_plain_fusion_and_is_trained_by_behaviour_cloning() {
    let mut config = tiny();
    let device = Device::flex().autodiff();
    let corpus = corpus(&config);
    let batch = batch(&config, &corpus, 0, &device);
    let plain = terms(
        &model(&config, &device),
        &batch,
        Objective::Full,
        &config.train,
        0,
    );
    config.model.film = true;
    let model = model(&config, &device);
    let out = terms(&model, &batch, Objective::Full, &config.train, 0);
    // FiLM's maps start at zero (and draw nothing from the seed): the same loss exactly.
    assert_eq!(values(out.bc.clone()), values(plain.bc));
    let norms = grad_norms_of(&model, out.bc);
    for map in ["pre_fusion.film.gamma", "pre_fusion.film.beta"] {
        assert!(summed(&norms, map) > 0.0, "BC trains {map}: {norms:?}");
    }
}

#[test]
fn a_separate_text_encoder_is_trained_by_the_sentences_behaviour_cloning_alone() {
    let mut config = tiny();
    config.model.separate_text_encoder = true;
    let device = Device::flex().autodiff();
    let model = model(&config, &device);
    let corpus = corpus(&config);
    let all = config.train.batch;
    let batch = batch(&config, &corpus, all, &device);
    let out = terms(&model, &batch, Objective::Full, &config.train, 0);
    let align = grad_norms_of(&model, out.align_nll.unwrap());
    assert!(summed(&align, "encoder") > 0.0, "{align:?}");
    assert_eq!(summed(&align, "text_encoder"), 0.0, "{align:?}");
    let out = terms(&model, &batch, Objective::Full, &config.train, 0);
    let bc = grad_norms_of(&model, out.bc);
    assert!(summed(&bc, "text_encoder") > 0.0, "{bc:?}");
    assert_eq!(
        summed(&bc, "encoder"),
        0.0,
        "no labeled segment's BC goes through the video's encoder: {bc:?}"
    );
}

#[test]
fn with_a_change_token_training_and_evaluation_posteriors_agree() {
    let mut config = tiny();
    config.model.change_token = true;
    config.check().unwrap();
    training_posterior_matches_encode_video(config.clone());
    config.model.posterior_frames = 0;
    assert!(
        config.check().is_err(),
        "a change token needs every frame valid"
    );
}

#[test]
fn the_parameter_estimate_bounds_the_built_model_closely() {
    let cpu = Config::parse(include_str!("../../assets/configs/cpu.toml")).unwrap();
    let mut variants = vec![tiny(), cpu.clone()];
    let mut linear = cpu.clone();
    linear.model.stem = groot_core::model::Stem::Linear;
    linear.model.patch_size = 16;
    linear.model.vit_layers = 2;
    linear.model.film = false;
    linear.model.separate_text_encoder = false;
    linear.model.spatial_video = false;
    linear.model.state_targets = 18;
    linear.model.memory = 16;
    variants.push(linear);
    let vocab = tokenizer().vocab_size();
    for config in variants {
        let built = model(&config, &Device::flex()).num_params() as u128;
        let estimate = config.model.param_estimate(vocab);
        assert!(
            built <= estimate && estimate * 100 <= built * 105,
            "built {built}, estimated {estimate}"
        );
        config.model.check_size(vocab).unwrap();
    }
    let paper = Config::parse(include_str!("../../assets/configs/paper.toml")).unwrap();
    paper
        .model
        .check_size(vocab)
        .expect("paper.toml is within the bound");
    let mut huge = cpu;
    huge.model.d_model = 4096;
    huge.model.decoder_layers = 64;
    huge.check().expect("every size alone is within its bound");
    let err = huge.model.check_size(vocab).unwrap_err().to_string();
    assert!(
        err.contains("parameters") && err.contains("536870912"),
        "{err}"
    );
}

#[test]
fn the_demo_s_later_stages_change_only_the_schedule_of_cpu_toml() {
    let cpu = Config::parse(include_str!("../../assets/configs/cpu.toml")).unwrap();
    let stage = |text: &str, (lr, lr_final): (f64, f64), decay_steps: usize| {
        let next = Config::parse(text).unwrap();
        assert_eq!(next.model, cpu.model);
        let mut expected = cpu.train.clone();
        (expected.lr, expected.lr_final) = (lr, lr_final);
        (expected.decay_steps, expected.beta_warmup) = (decay_steps, 0);
        assert_eq!(next.train, expected);
        next
    };
    let second = include_str!("../../assets/configs/cpu_continue.toml");
    stage(second, (5e-4, 5e-5), 6000);
    let third = include_str!("../../assets/configs/cpu_third.toml");
    let third = stage(third, (1.5e-4, 1.5e-5), 4500);
    let demo =
        Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/demo/run/config.toml"))
            .unwrap();
    assert_eq!(demo, third, "the bundled demo is the third stage's run");
}
