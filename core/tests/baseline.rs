//! The state-input baseline: it learns the oracle's actions from the true state, and its
//! closed-loop evaluation runs the layouts `groot eval` poses.

use groot_core::baseline::{
    StatePolicyOptions, StateSteps, evaluate_state_policy, frequency_bc, held_out_bc,
    train_state_policy,
};
use groot_core::data::Dataset;
use groot_core::data::generate::{GenConfig, generate};
use groot_core::env::tabletop::TabletopConfig;
use groot_core::env::tabletop::tasks::Family;
use groot_core::model::Config;
use groot_core::model::action::Bins;

#[test]
fn a_state_policy_learns_the_oracle_from_the_true_state_and_is_rolled_out_per_family() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let config = GenConfig {
        episodes: 320,
        label_fraction: 0.5,
        seed: 11,
        tabletop: TabletopConfig {
            width: 16,
            height: 16,
            ..TabletopConfig::default()
        },
        episodes_per_shard: 20,
        ..GenConfig::default()
    };
    generate(&config, &data, false, &|| {}).unwrap();
    let dataset = Dataset::open(&data).unwrap();
    let config = Config::resolve("tiny", &[]).unwrap();
    let bins = Bins::of(&config.model);
    let training = StateSteps::load(&dataset, &(0..300).collect::<Vec<_>>(), bins).unwrap();
    let held_out = StateSteps::load(&dataset, &(300..320).collect::<Vec<_>>(), bins).unwrap();
    let options = StatePolicyOptions {
        history: 2,
        width: 64,
        depth: 2,
        steps: 600,
        batch: 64,
        val_every: 200,
    };
    let device = burn::tensor::Device::flex();
    let mut train = config.train.clone();
    (train.lr, train.decay_steps) = (3e-3, 0);
    let (policy, curve) = train_state_policy(
        &training,
        &held_out,
        &options,
        &config.model,
        &train,
        &device,
        |_, _| {},
    )
    .unwrap();
    assert_eq!(
        curve.iter().map(|c| c.step).collect::<Vec<_>>(),
        vec![199, 399, 599]
    );
    let frequencies = frequency_bc(&training, &held_out, config.model.action_bins);
    let last = curve.last().unwrap().bc;
    assert!(
        last < frequencies - 0.1,
        "held-out BC {last} against the actions' own frequencies {frequencies}: the state is read"
    );
    assert!(curve[0].bc > last, "held-out BC falls: {curve:?}");
    assert_eq!(
        held_out_bc(&policy, &held_out, 2, &device),
        last,
        "the same scoring"
    );
    let tabletop = TabletopConfig::default();
    let results =
        evaluate_state_policy(&policy, 2, bins, &tabletop, &Family::ALL, 2, 0, &device).unwrap();
    assert_eq!(
        results.iter().map(|r| r.family).collect::<Vec<_>>(),
        Family::ALL.to_vec()
    );
    assert!(
        results
            .iter()
            .all(|r| r.score.episodes == 2 && r.named.episodes == 2)
    );
}
