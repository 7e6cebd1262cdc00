//! The scripted oracle solves every family.

use groot_core::env::tabletop::TabletopConfig;
use groot_core::env::tabletop::oracle::{OracleConfig, evaluate};
use groot_core::env::tabletop::tasks::Family;

#[test]
fn the_oracle_succeeds_on_at_least_95_percent_of_every_family() {
    let scores = evaluate(
        &TabletopConfig::default(),
        OracleConfig::default(),
        &Family::ALL,
        40,
        0,
        &|| {},
    )
    .unwrap();
    for s in &scores {
        assert_eq!(s.episodes, 40);
        assert!(
            s.rate() >= 0.95,
            "{}: {}/{}",
            s.family,
            s.successes,
            s.episodes
        );
        assert!(
            s.mean_steps > 3.0 && s.mean_steps < 150.0,
            "{}: {}",
            s.family,
            s.mean_steps
        );
    }
}

#[test]
fn the_oracle_is_deterministic_given_its_seed() {
    let run = || {
        evaluate(
            &TabletopConfig::default(),
            OracleConfig::default(),
            &[Family::Separate],
            6,
            4,
            &|| {},
        )
        .unwrap()
    };
    assert_eq!(run(), run());
}
