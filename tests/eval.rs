//! Evaluation's instructions: the no-instruction baseline is the prior, reference videos show
//! their task plainly, the curated reference set regenerates, and `groot eval` prints a
//! column per instruction kind.

use std::path::Path;

use burn::tensor::Device;
use groot_core::env::Environment;
use groot_core::env::tabletop::tasks::{Family, Task};
use groot_core::env::tabletop::{Tabletop, TabletopConfig, TaskSpec};
use groot_core::eval::references::{self, CURATED_PER_FAMILY, INSIDE_GROUP, TOUCHING};
use groot_core::eval::{
    Condition, Curated, InstructionKind, Instructor, References, eval_seed, reference_video,
};
use groot_core::model::{Agent, Config, Groot, WordPieces};

mod common;
use common::{groot, ok, p};

fn small_table() -> TabletopConfig {
    TabletopConfig {
        width: 16,
        height: 16,
        ..TabletopConfig::default()
    }
}

fn tiny_agent() -> Agent {
    let config =
        Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/configs/tiny.toml"))
            .unwrap();
    let tokenizer = WordPieces::load_bundled();
    let device = Device::flex();
    let model = Groot::init(&config.model, tokenizer.vocab_size(), &device);
    Agent::new(model, config.model, tokenizer, device)
}

fn instructor(kind: InstructionKind) -> Instructor {
    Instructor::new(Condition {
        kind,
        references: References::Random,
    })
    .unwrap()
}

#[test]
fn no_instruction_is_the_prior_on_the_first_frame_whatever_the_sentence() {
    let agent = tiny_agent();
    let (mut env, mut spare) = (
        Tabletop::new(small_table()).unwrap(),
        Tabletop::new(small_table()).unwrap(),
    );
    let seed = eval_seed(0, Family::BlockToBlock, 0);
    let first = env
        .reset(seed, TaskSpec::Family(Family::BlockToBlock))
        .unwrap();
    let (none, text) = (
        instructor(InstructionKind::None),
        instructor(InstructionKind::Text),
    );
    let latent = |env: &Tabletop, spare: &mut Tabletop, who: &Instructor| {
        who.latent(&agent, env, &first, spare, (0, seed)).unwrap()
    };
    let prior = latent(&env, &mut spare, &none);
    assert_eq!(prior, agent.encode_prior(&first).unwrap());
    let said = latent(&env, &mut spare, &text);

    let mut state = env.save();
    state.instruction = "push the yellow star to the bottom right corner".into();
    env.restore(&state);
    assert_eq!(latent(&env, &mut spare, &none), prior);
    assert_ne!(
        latent(&env, &mut spare, &text),
        said,
        "the text baseline does read the sentence"
    );
}

/// The distance from a separate task's block to the nearest block it is to leave, and to
/// their centroid, on the table at reset.
fn separation(env: &Tabletop) -> (f32, f32) {
    let Task::Separate(task) = env.task() else {
        panic!("not a separate task: {:?}", env.task())
    };
    let scene = env.start_scene();
    let at = scene.position(task.block);
    let nearest = task
        .from
        .iter()
        .map(|b| scene.position(*b).distance(at))
        .fold(f32::INFINITY, f32::min);
    (nearest, task.centroid(&scene).distance(at))
}

#[test]
fn separate_references_start_with_the_block_touching_the_blocks_it_leaves() {
    let (mut env, mut reference) = (
        Tabletop::new(small_table()).unwrap(),
        Tabletop::new(small_table()).unwrap(),
    );
    let mut apart_by_plain_reset = 0;
    for index in 0..12 {
        let seed = eval_seed(0, Family::Separate, index);
        env.reset(seed, TaskSpec::Family(Family::Separate)).unwrap();
        let task = TaskSpec::Exact(env.task().clone());
        let frames = reference_video(&mut reference, task.clone(), seed).unwrap();
        let (nearest, centroid) = separation(&reference);
        assert!(
            nearest < TOUCHING && centroid < INSIDE_GROUP,
            "episode {index}: the reference's block starts {nearest:.3} m from the nearest \
             block and {centroid:.3} m from the group"
        );
        assert!(reference.success() && frames.len() == reference.steps() + 1);

        reference.reset(seed, task).unwrap();
        let (nearest, centroid) = separation(&reference);
        apart_by_plain_reset += usize::from(nearest >= TOUCHING || centroid >= INSIDE_GROUP);
    }
    assert!(
        apart_by_plain_reset > 0,
        "a plain reset for the exact task never put the block away from the group"
    );
}

#[test]
fn curated_references_are_five_per_family_and_each_regenerates_a_plain_oracle_success() {
    let curated = Curated::bundled().unwrap();
    let mut env = Tabletop::new(small_table()).unwrap();
    for family in Family::ALL {
        let entries = &curated.families[&family];
        assert_eq!(entries.len(), CURATED_PER_FAMILY, "{family}");
        for entry in entries {
            assert_eq!(
                references::curate(&mut env, family, entry.seed).as_ref(),
                Some(entry),
                "{family} seed {}",
                entry.seed
            );
            // The curated layout is the one the benchmark's own reset draws from that seed.
            env.reset(entry.seed, TaskSpec::Family(family)).unwrap();
            assert_eq!(env.task(), &entry.task, "{family} seed {}", entry.seed);
        }
    }
    let missing = r#"{"about": "", "block_set": "eight", "families": {}}"#;
    let e = Curated::parse(missing).unwrap_err().to_string();
    assert!(e.contains("block_to_block") && e.contains('5'), "{e}");
}

#[test]
fn curated_references_demonstrate_the_episodes_exact_task() {
    let curated = Curated::bundled().unwrap();
    let (mut env, mut reference) = (
        Tabletop::new(small_table()).unwrap(),
        Tabletop::new(small_table()).unwrap(),
    );
    for family in Family::ALL {
        let layouts: Vec<_> = curated.families[&family]
            .iter()
            .map(|e| {
                env.reset(e.seed, TaskSpec::Family(family)).unwrap();
                env.save().start.blocks
            })
            .collect();
        for index in 0..2 {
            let seed = eval_seed(1, family, index);
            env.reset(seed, TaskSpec::Family(family)).unwrap();
            let frames = curated
                .reference_video(&mut reference, env.task(), index)
                .unwrap();
            assert_eq!(reference.task(), env.task(), "{family} {index}");
            assert!(reference.success() && frames.len() == reference.steps() + 1);
            if family == Family::BlockToBlock {
                // Any two blocks can be posed on any layout: the reference is on a curated one.
                assert!(layouts.contains(&reference.save().start.blocks));
            }
            // The same whatever the evaluation seed's other episodes: fixed per task.
            let again = curated
                .reference_video(&mut reference, env.task(), index)
                .unwrap();
            assert!(again == frames, "{family} {index}: not deterministic");
        }
    }
}

/// Prints the curated set: the first five seeds per family from 0 up that
/// `references::curate` accepts. `cargo test --test eval -- --ignored --nocapture` and paste
/// into assets/references/tabletop.json.
#[test]
#[ignore = "regenerates assets/references/tabletop.json"]
fn print_curated_references() {
    let mut env = Tabletop::new(small_table()).unwrap();
    let mut families = serde_json::Map::new();
    for family in Family::ALL {
        let picked: Vec<_> = (0..)
            .filter_map(|seed| references::curate(&mut env, family, seed))
            .take(CURATED_PER_FAMILY)
            .collect();
        families.insert(family.name().into(), serde_json::to_value(picked).unwrap());
    }
    println!("{}", serde_json::to_string_pretty(&families).unwrap());
}

#[test]
fn eval_prints_a_column_per_instruction_with_the_no_instruction_baseline() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, run) = (tmp.path().join("data"), tmp.path().join("run"));
    let generate = ["gen", "tabletop", "--episodes", "5", "--image-size", "16"];
    ok(groot(&[&generate[..], &["--out", p(&data)]].concat()));
    let train = [
        "train",
        "--data",
        p(&data),
        "--config",
        "tiny",
        "--out",
        p(&run),
    ];
    ok(groot(&[&train[..], &["--steps", "1"]].concat()));
    let eval = ["eval", "--ckpt", p(&run), "--episodes", "1"];
    let families = ["--families", "block_to_block,separate"];
    let table = ok(groot(
        &[&eval[..], &families, &["--instruction", "text,video,none"]].concat(),
    ));
    let lines: Vec<&str> = table.lines().collect();
    let header = lines
        .iter()
        .find(|l| l.starts_with("| family"))
        .unwrap_or_else(|| panic!("no table header in\n{table}"));
    assert_eq!(*header, "| family | text | video | none |", "{table}");
    for row in ["| block_to_block |", "| separate |", "| overall |"] {
        let line = lines.iter().find(|l| l.starts_with(row)).unwrap();
        assert_eq!(line.matches('%').count(), 3, "{line}");
    }

    let all = ["--instruction", "all", "--references", "random,curated"];
    let json = ok(groot(
        &[&eval[..], &families, &all, &["--seeds", "0,1", "--json"]].concat(),
    ));
    let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    let kinds: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    assert_eq!(kinds.len(), 4, "{kinds:?}");
    for kind in ["text", "video", "video_curated", "none"] {
        for family in ["block_to_block", "separate", "overall"] {
            let cell = &v[kind][family];
            let mean = cell["mean"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&mean), "{kind} {family}: {cell}");
            assert!(cell["standard_error"].as_f64().unwrap() >= 0.0);
            assert_eq!(cell["rates"].as_array().unwrap().len(), 2, "{cell}");
        }
    }
}
