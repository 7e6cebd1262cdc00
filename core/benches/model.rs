//! GROOT-2 on the CPU: training segments per second of the cpu config (L_dem + L_lab,
//! backward, global clip, AdamW), and the policy's step latency at t = 1 and t = 200, through
//! the decoder memory against recomputing the whole history.

use std::path::Path;

use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use groot_core::data::Dataset;
use groot_core::data::generate::{GenConfig, generate};
use groot_core::env::Frame;
use groot_core::kernels::AdamW;
use groot_core::model::{Agent, Config, Groot, Memory, WordPieces};
use groot_core::train::{Corpus, Demonstrations, terms};

fn cpu_config() -> Config {
    Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/configs/cpu.toml")).unwrap()
}

fn corpus(config: &Config, dir: &Path) -> Corpus {
    let data = GenConfig {
        episodes: 60,
        seed: 1,
        ..GenConfig::default()
    };
    generate(&data, dir, false, &|| {}).unwrap();
    Corpus::load(
        &Dataset::open(dir).unwrap(),
        &WordPieces::load_bundled(),
        &config.model,
    )
    .unwrap()
}

fn training(c: &mut Criterion) {
    let config = cpu_config();
    let tmp = tempfile::tempdir().unwrap();
    let corpus = corpus(&config, &tmp.path().join("data"));
    let device = Device::flex().autodiff();
    let mut model = Groot::init(
        &config.model,
        WordPieces::load_bundled().vocab_size(),
        &device,
    );
    let mut optimizer = config.train.optimizer();
    let t = &config.train;
    let mut step = 0;
    let mut group = c.benchmark_group("train_step");
    group
        .sample_size(10)
        .throughput(Throughput::Elements(t.batch as u64));
    group.bench_function("cpu_config", |b| {
        b.iter(|| {
            let (segments, labeled, eps) = corpus
                .sample(
                    t.seed,
                    step,
                    t.objective,
                    t.batch,
                    t.segment,
                    config.model.z_dim,
                    false,
                )
                .unwrap();
            step += 1;
            let batch = corpus.batch(segments, labeled, &eps, t.segment, &config.model, &device);
            let out = terms(&model, &batch, t.objective, t, usize::MAX);
            let grads = GradientsParams::from_grads(out.loss.backward(), &model);
            model = optimizer.step(t.lr, model.clone(), grads, t.clip_norm).0;
        })
    });
    group.finish();
}

fn policy(c: &mut Criterion) {
    let config = cpu_config();
    let tmp = tempfile::tempdir().unwrap();
    let corpus = corpus(&config, &tmp.path().join("data"));
    let device = Device::flex();
    let model = Groot::init(
        &config.model,
        WordPieces::load_bundled().vocab_size(),
        &device,
    );
    let mut agent = Agent::new(
        model,
        config.model.clone(),
        WordPieces::load_bundled(),
        device.clone(),
    );
    let frames: Vec<Frame> = (0..200)
        .map(|t| {
            let e = corpus.episode(t % corpus.len());
            e.frame(t % e.length())
        })
        .collect();
    let z = vec![0.1; config.model.z_dim];
    let mut group = c.benchmark_group("policy_step");
    for t in [1usize, 200] {
        agent.reset(&z).unwrap();
        for f in &frames[..t - 1] {
            agent.step(f).unwrap();
        }
        group.bench_function(format!("memory/t={t}"), |b| {
            b.iter_batched(
                || agent.clone(),
                // The agent is returned, so its drop (a copy of the whole model, ~2 ms) is
                // not timed: criterion drops routine outputs after measuring.
                |mut a| {
                    let d = a.step(&frames[t - 1]).unwrap();
                    (a, d)
                },
                BatchSize::SmallInput,
            )
        });
        let history: Vec<&Frame> = frames[..t].iter().collect();
        group.bench_function(format!("recompute/t={t}"), |b| {
            b.iter(|| {
                let tokens = agent.model().observe(agent.patches(&history).unwrap());
                let z = Tensor::<2>::from_data(TensorData::new(z.clone(), [1, z.len()]), &device);
                agent
                    .model()
                    .policy(z, tokens, &Memory::default())
                    .0
                    .into_data()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, training, policy);
criterion_main!(benches);
