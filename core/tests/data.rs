//! Datasets: generation, reading back, replay, the label split and bad input.

use groot_core::data::generate::{GenConfig, generate};
use groot_core::data::manifest::MANIFEST;
use groot_core::data::verify::replay_all;
use groot_core::data::{Dataset, Manifest};
use groot_core::env::tabletop::TabletopConfig;
use groot_core::env::tabletop::tasks::{Family, Objective};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

fn small(episodes: usize, seed: u64) -> GenConfig {
    GenConfig {
        episodes,
        label_fraction: 0.4,
        seed,
        tabletop: TabletopConfig {
            width: 32,
            height: 32,
            ..TabletopConfig::default()
        },
        episodes_per_shard: 4,
        ..GenConfig::default()
    }
}

fn generated(dir: &Path, config: &GenConfig) -> Manifest {
    generate(config, dir, false, &|| {}).unwrap()
}

fn error(result: anyhow::Result<impl Sized>) -> String {
    match result {
        Ok(_) => panic!("expected an error"),
        Err(e) => format!("{e:#}"),
    }
}

#[test]
fn a_generated_dataset_replays_to_identical_frames_from_seeds_and_actions() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    let manifest = generated(&dir, &small(10, 1));
    assert_eq!(manifest.episodes.len(), 10);
    assert_eq!(manifest.shards.len(), 3);
    let dataset = Dataset::open(&dir).unwrap();
    assert_eq!(replay_all(&dataset, &|| {}).unwrap(), vec![]);
    for (k, record) in manifest.episodes.iter().enumerate() {
        assert_eq!(record.family, Family::ALL[k % 5]);
        assert!(record.success);
        let episode = dataset.episode(k).unwrap();
        assert_eq!(episode.frame(0).width, 32);
        // The stored final state satisfies the task; the first does not.
        let blocks = manifest.block_set.blocks();
        let (first, last) = (
            episode.state(0).unwrap(),
            episode.state(record.length).unwrap(),
        );
        let scene = |s| groot_core::env::tabletop::scene::Scene::new(blocks, s);
        assert!(record.task.success(&scene(&last), &scene(&first)));
        assert!(!record.task.success(&scene(&first), &scene(&first)));
        assert_eq!(episode.rows.rewards[record.length - 1], 1.0);
    }
}

#[test]
fn a_tampered_frame_is_caught_by_the_replay() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    let manifest = generated(&dir, &small(3, 2));
    let shape = Dataset::open(&dir).unwrap().shape();
    let shard = dir.join(&manifest.shards[0].file);
    let mut rows =
        groot_core::data::shard::Rows::read(&shard, manifest.shards[0].rows, shape).unwrap();
    let row = manifest.episodes[1].offset + 5;
    rows.frames[row * shape.frame_len() + 7] ^= 1;
    rows.write(&shard, shape).unwrap();
    let mismatches = replay_all(&Dataset::open(&dir).unwrap(), &|| {}).unwrap();
    assert_eq!(mismatches.len(), 1);
    assert_eq!(
        (mismatches[0].episode, mismatches[0].row, mismatches[0].what),
        (1, 5, "frame")
    );
}

#[test]
fn generation_is_deterministic_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    generated(&a, &small(6, 7));
    generated(&b, &small(6, 7));
    let files = |d: &Path| {
        let mut names: Vec<_> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        names.sort();
        names
    };
    assert_eq!(files(&a), files(&b));
    for name in files(&a) {
        assert_eq!(
            std::fs::read(a.join(&name)).unwrap(),
            std::fs::read(b.join(&name)).unwrap(),
            "{name:?}"
        );
    }
    let c = tmp.path().join("c");
    generated(&c, &small(6, 8));
    assert_ne!(
        std::fs::read(a.join(MANIFEST)).unwrap(),
        std::fs::read(c.join(MANIFEST)).unwrap()
    );
}

#[test]
fn labels_are_hidden_per_family_and_can_be_redrawn_for_any_fraction() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    let manifest = generated(&dir, &small(20, 3));
    // 40% of 20: 8 labels, dealt out over the families in turn.
    let per_family: Vec<usize> = Family::ALL
        .iter()
        .map(|f| manifest.episodes_of(*f).filter(|e| e.labeled).count())
        .collect();
    assert_eq!(per_family.iter().sum::<usize>(), 8);
    assert!(
        per_family.iter().all(|n| (1..=2).contains(n)),
        "{per_family:?}"
    );
    assert!(manifest.episodes.iter().all(|e| !e.instruction.is_empty()));
    let all = Dataset::open(&dir)
        .unwrap()
        .with_label_fraction(1.0)
        .unwrap();
    assert!(all.manifest().episodes.iter().all(|e| e.labeled));
    let some = Dataset::open(&dir)
        .unwrap()
        .with_label_fraction(0.4)
        .unwrap();
    assert_eq!(some.manifest().episodes, manifest.episodes);
    assert!(
        Dataset::open(&dir)
            .unwrap()
            .with_label_fraction(1.5)
            .is_err()
    );
}

#[test]
fn an_interrupted_generation_leaves_nothing_that_reads_as_a_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    let done = AtomicUsize::new(0);
    let result = std::panic::catch_unwind(|| {
        generate(&small(12, 4), &dir, false, &|| {
            assert!(
                !dir.exists(),
                "the output appeared before the dataset was complete"
            );
            if done.fetch_add(1, Ordering::SeqCst) == 6 {
                panic!("interrupted");
            }
        })
    });
    assert!(result.is_err());
    assert!(!dir.exists());
    let leftovers: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn an_existing_output_is_kept_unless_forced() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    std::fs::create_dir(&dir).unwrap();
    let err = error(generate(&small(2, 5), &dir, false, &|| {}));
    assert!(
        err.contains("already exists") && err.contains("--force"),
        "{err}"
    );
    generate(&small(2, 5), &dir, true, &|| {}).unwrap();
    assert_eq!(Dataset::open(&dir).unwrap().len(), 2);
}

#[test]
fn bad_generation_settings_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    let mut config = small(2, 0);
    config.label_fraction = 1.2;
    assert!(error(generate(&config, &dir, false, &|| {})).contains("outside [0, 1]"));
    assert!(error(Family::from_name("stack")).contains("unknown task family 'stack'"));
    assert!(!dir.exists());
}

#[test]
fn a_missing_or_malformed_manifest_is_an_error_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let err = error(Dataset::open(&tmp.path().join("nowhere")));
    assert!(
        err.contains("nowhere") && err.contains("no such dataset directory"),
        "{err}"
    );
    let err = error(Dataset::open(tmp.path()));
    assert!(
        err.contains(MANIFEST) && err.contains("cannot read"),
        "{err}"
    );
    std::fs::write(tmp.path().join(MANIFEST), "{\"format\": ").unwrap();
    let err = error(Dataset::open(tmp.path()));
    assert!(err.contains(MANIFEST) && err.contains("malformed"), "{err}");
}

#[test]
fn a_manifest_that_disagrees_with_its_shards_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    let manifest = generated(&dir, &small(4, 6));
    let rewrite = |edit: &dyn Fn(&mut Manifest)| {
        let mut m = manifest.clone();
        edit(&mut m);
        std::fs::write(dir.join(MANIFEST), serde_json::to_vec(&m).unwrap()).unwrap();
    };
    // The shard holds 64x64 frames according to the manifest, but 32x32 were written.
    rewrite(&|m| {
        m.image.width = 64;
        m.image.height = 64;
    });
    let err = error(Dataset::open(&dir));
    assert!(err.contains("episodes-00000.safetensors"), "{err}");
    // An episode reaching past the end of its shard.
    rewrite(&|m| m.episodes[0].length = 10_000);
    assert!(error(Dataset::open(&dir)).contains("episode 0 needs rows"));
    // A shard whose tensors have the wrong row count.
    rewrite(&|m| m.shards[0].rows += 1);
    let err = error(Dataset::open(&dir));
    assert!(err.contains("episodes-00000.safetensors"), "{err}");
}

#[test]
fn a_hostile_manifest_is_refused_before_anything_is_allocated_or_opened() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    let manifest = generated(&dir, &small(4, 6));
    let refused = |edit: &dyn Fn(&mut Manifest), says: &str| {
        let mut m = manifest.clone();
        edit(&mut m);
        std::fs::write(dir.join(MANIFEST), serde_json::to_vec(&m).unwrap()).unwrap();
        let err = error(Dataset::open(&dir));
        assert!(err.contains(says), "expected '{says}': {err}");
    };
    refused(
        &|m| m.episodes[1].length = usize::MAX,
        "more than the 100000",
    );
    refused(&|m| m.episodes[1].offset = usize::MAX, "overflow");
    refused(&|m| m.image.width = 65536, "over the 4096-pixel limit");
    for name in [
        "../../etc/passwd",
        "/etc/passwd",
        "..",
        "sub/episodes.safetensors",
        ".hidden",
    ] {
        refused(&|m| m.shards[0].file = name.into(), "not a plain file name");
    }
}

#[test]
fn a_truncated_or_missing_shard_is_an_error_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    let manifest = generated(&dir, &small(4, 6));
    let shard = dir.join(&manifest.shards[0].file);
    let bytes = std::fs::read(&shard).unwrap();
    std::fs::write(&shard, &bytes[..bytes.len() - 100]).unwrap();
    let err = error(Dataset::open(&dir));
    assert!(
        err.contains("episodes-00000.safetensors") && err.contains("truncated"),
        "{err}"
    );
    std::fs::remove_file(&shard).unwrap();
    let err = error(Dataset::open(&dir));
    assert!(
        err.contains("episodes-00000.safetensors") && err.contains("missing"),
        "{err}"
    );
}

fn dir_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum()
}

#[test]
fn state_only_shards_render_the_same_frames_as_stored_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let (stored, rendered) = (tmp.path().join("stored"), tmp.path().join("rendered"));
    let config = small(10, 4);
    generated(&stored, &config);
    let state_only = GenConfig {
        frames: groot_core::data::manifest::FrameStorage::Rendered,
        ..config
    };
    let manifest = generated(&rendered, &state_only);
    let (a, b) = (
        Dataset::open(&stored).unwrap(),
        Dataset::open(&rendered).unwrap(),
    );
    for k in 0..manifest.episodes.len() {
        let (x, y) = (a.episode(k).unwrap(), b.episode(k).unwrap());
        assert!(y.rows.frames.is_empty(), "episode {k} stored frames");
        assert_eq!(x.record, y.record);
        assert_eq!(x.rows.states, y.rows.states);
        for t in 0..=x.length() {
            assert!(x.frame(t) == y.frame(t), "episode {k} frame {t}");
        }
    }
    // Replay compares the rendered frames with the environment's, bit for bit.
    assert_eq!(replay_all(&b, &|| {}).unwrap(), vec![]);
    assert!(dir_bytes(&rendered) * 5 < dir_bytes(&stored));
}

#[test]
fn replay_finds_a_state_only_episode_whose_state_was_altered() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    let config = GenConfig {
        frames: groot_core::data::manifest::FrameStorage::Rendered,
        ..small(5, 2)
    };
    let manifest = generated(&dir, &config);
    let shard = dir.join(&manifest.shards[0].file);
    let shape = Dataset::open(&dir).unwrap().shape();
    let rows = manifest.shards[0].rows;
    let mut all = groot_core::data::shard::Rows::read(&shard, rows, shape).unwrap();
    // Move block 0 of episode 0's third state by 1 cm.
    all.states[2 * shape.state_dim + 2] += 0.01;
    all.write(&shard, shape).unwrap();
    let mismatches = replay_all(&Dataset::open(&dir).unwrap(), &|| {}).unwrap();
    assert_eq!(mismatches.len(), 1, "{mismatches:?}");
    assert_eq!((mismatches[0].episode, mismatches[0].row), (0, 2));
}
