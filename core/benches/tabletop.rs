//! Environment steps per second (with and without rendering) and dataset generation
//! throughput. Steps replay real oracle episodes, so the actions have the sizes and the
//! contacts that datasets have.

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use groot_core::data::generate::{GenConfig, generate};
use groot_core::env::Environment;
use groot_core::env::tabletop::oracle::{Oracle, OracleConfig};
use groot_core::env::tabletop::tasks::Family;
use groot_core::env::tabletop::{Tabletop, TabletopConfig, TaskSpec};

/// (seed, family, actions) of some successful oracle episodes, one per family and seed.
fn recorded_episodes() -> Vec<(u64, Family, Vec<[f32; 2]>)> {
    let mut env = Tabletop::new(TabletopConfig::default()).unwrap();
    let mut out = Vec::new();
    for seed in 0..4 {
        for family in Family::ALL {
            env.reset(seed, TaskSpec::Family(family)).unwrap();
            let mut oracle = Oracle::new(OracleConfig::default(), seed);
            let mut actions = Vec::new();
            loop {
                let action = oracle.act(&env);
                actions.push(action);
                if env.advance(action).done {
                    break;
                }
            }
            out.push((seed, family, actions));
        }
    }
    out
}

fn steps(c: &mut Criterion) {
    let episodes = recorded_episodes();
    let total: usize = episodes.iter().map(|e| e.2.len()).sum();
    let mut group = c.benchmark_group("tabletop_steps");
    group.throughput(Throughput::Elements(total as u64));
    let mut env = Tabletop::new(TabletopConfig::default()).unwrap();
    group.bench_function("physics_only", |b| {
        b.iter(|| {
            for (seed, family, actions) in &episodes {
                env.reset(*seed, TaskSpec::Family(*family)).unwrap();
                for a in actions {
                    std::hint::black_box(env.advance(*a));
                }
            }
        })
    });
    group.bench_function("physics_and_64x64_frame", |b| {
        b.iter(|| {
            for (seed, family, actions) in &episodes {
                env.reset(*seed, TaskSpec::Family(*family)).unwrap();
                for a in actions {
                    std::hint::black_box(env.step(a));
                }
            }
        })
    });
    group.finish();

    let mut group = c.benchmark_group("tabletop_render");
    group.throughput(Throughput::Elements(1));
    env.reset(0, TaskSpec::Family(Family::Separate)).unwrap();
    group.bench_function("frame_64x64", |b| {
        b.iter(|| std::hint::black_box(env.render()))
    });
    group.finish();
}

fn generation(c: &mut Criterion) {
    const EPISODES: usize = 40;
    let mut group = c.benchmark_group("gen_tabletop");
    group.sample_size(10);
    group.throughput(Throughput::Elements(EPISODES as u64));
    let config = GenConfig {
        episodes: EPISODES,
        episodes_per_shard: 20,
        ..GenConfig::default()
    };
    group.bench_function("episodes_64x64_all_cores", |b| {
        b.iter_batched(
            || tempfile::tempdir().unwrap(),
            |tmp| generate(&config, &tmp.path().join("ds"), false, &|| {}).unwrap(),
            BatchSize::PerIteration,
        )
    });
    group.finish();
}

criterion_group!(benches, steps, generation);
criterion_main!(benches);
