//! The bundled demo (assets/demo/): a checkpoint `groot train` wrote and a slice of its
//! dataset. It loads, encodes both modalities, steps, and its dataset replays exactly.

use std::path::Path;

use groot_core::data::Dataset;
use groot_core::data::verify::replay_all;
use groot_core::model::Agent;

fn demo() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/demo"))
}

#[test]
fn the_bundled_demo_checkpoint_loads_and_acts_on_its_dataset() {
    let mut agent = Agent::load(&demo().join("run")).unwrap();
    let data = Dataset::open(&demo().join("data")).unwrap();
    assert_eq!(
        agent.config().image_size,
        data.manifest().image.width as usize
    );
    let episode = data.episode(0).unwrap();
    let frames: Vec<_> = (0..=episode.length()).map(|t| episode.frame(t)).collect();
    let from_video = agent.encode_video(&frames).unwrap();
    let from_text = agent.encode_text(&episode.record.instruction).unwrap();
    assert_eq!(from_video.mu.len(), from_text.mu.len());
    agent.reset(&from_text.mu).unwrap();
    for frame in &frames[..5] {
        let d = agent.step(frame).unwrap();
        for axis in &d.probs {
            assert!((axis.iter().sum::<f32>() - 1.0).abs() < 1e-4);
        }
    }
}

#[test]
fn the_bundled_demo_dataset_replays_exactly() {
    let data = Dataset::open(&demo().join("data")).unwrap();
    let mismatches = replay_all(&data, &|| {}).unwrap();
    assert!(mismatches.is_empty(), "{mismatches:?}");
    assert!(
        data.manifest().episodes.iter().any(|e| e.labeled)
            && data.manifest().episodes.iter().any(|e| !e.labeled)
    );
}

#[test]
fn the_bundled_demo_data_is_episodes_its_run_held_out_and_some_it_trained_on() {
    let data = Dataset::open(&demo().join("data")).unwrap();
    let held = groot_core::run::HeldOut::read(&demo().join("run"))
        .unwrap()
        .unwrap();
    let split: Vec<Option<bool>> = (0..data.len()).map(|k| held.trained_on(&data, k)).collect();
    let count = |v: Option<bool>| split.iter().filter(|s| **s == v).count();
    assert!(count(Some(false)) >= 200, "{} held out", count(Some(false)));
    assert!(count(Some(true)) >= 1, "none trained on");
    assert_eq!(count(None), 0);
}
