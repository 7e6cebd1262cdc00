//! `groot rollout`, the rollout session behind it and the panel, and the Rerun recordings:
//! what a recording holds is read back with the rerun crate.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use groot::session::{Instruction, Session, Setup};
use groot_core::env::tabletop::tasks::Family;
use groot_core::model::Agent;
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

fn groot() -> Command {
    Command::new(env!("CARGO_BIN_EXE_groot"))
}

/// Runs `command`; its standard output, after checking that it succeeded.
fn run_ok(command: &mut Command) -> String {
    let out = command.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn demo_run() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo/run")
}

/// Per entity: the chunks' rows on the step timeline (static rows under -1), and the
/// scalar values logged, in step order.
#[derive(Default, Debug)]
struct Entity {
    steps: Vec<i64>,
    scalars: Vec<f64>,
    texts: Vec<String>,
}

fn read_rrd(path: &Path) -> BTreeMap<String, Entity> {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut entities: BTreeMap<String, Entity> = BTreeMap::new();
    for msg in DecoderApp::decode_lazy(file) {
        let LogMsg::ArrowMsg(_, arrow) = msg.unwrap() else {
            continue;
        };
        let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
        let name = chunk
            .entity_path()
            .to_string()
            .trim_start_matches('/')
            .to_string();
        if name.starts_with("__") {
            continue;
        }
        let entity = entities.entry(name).or_default();
        let steps: Vec<i64> = match chunk.timelines().get(&"step".into()) {
            Some(column) => column.times_raw().to_vec(),
            None => vec![-1; chunk.num_rows()],
        };
        entity.steps.extend(&steps);
        for d in chunk.component_descriptors() {
            let id = d.component.as_str();
            if id.ends_with(":scalars") {
                for s in chunk.iter_slices::<f64>(d.component) {
                    entity.scalars.extend_from_slice(s);
                }
            }
            if id.ends_with(":text") {
                for s in chunk.iter_slices::<String>(d.component) {
                    entity.texts.extend(s.iter().map(|t| t.to_string()));
                }
            }
        }
    }
    entities
}

#[test]
fn an_oracle_rollout_is_recorded_step_by_step_and_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let (rrd, gif) = (dir.path().join("oracle.rrd"), dir.path().join("oracle.gif"));
    let said = run_ok(
        groot()
            .args([
                "rollout",
                "--policy",
                "oracle",
                "--family",
                "block_to_block",
                "--seed",
                "3",
            ])
            .arg("--rrd")
            .arg(&rrd)
            .arg("--gif")
            .arg(&gif),
    );
    assert!(said.starts_with("solved after "), "{said}");
    let steps: usize = said["solved after ".len()..]
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();

    let entities = read_rrd(&rrd);
    assert_eq!(
        entities["observation"].steps,
        (0..=steps as i64).collect::<Vec<_>>()
    );
    for name in [
        "action/x",
        "action/y",
        "action_probs/x",
        "action_probs/y",
        "success",
        "distance",
    ] {
        assert_eq!(
            entities[name].steps,
            (0..steps as i64).collect::<Vec<_>>(),
            "{name}"
        );
    }
    let success = &entities["success"].scalars;
    assert_eq!(success.len(), steps);
    assert_eq!(
        *success.last().unwrap(),
        1.0,
        "the last step solves the task"
    );
    assert!(
        success[..steps - 1].iter().all(|s| *s == 0.0),
        "the episode ends at its first success"
    );
    assert!(
        entities["distance"]
            .scalars
            .iter()
            .all(|d| d.is_finite() && *d >= 0.0)
    );
    let about = &entities["instruction"];
    assert_eq!(about.steps, vec![-1], "the instruction is static");
    assert!(
        about.texts[0].contains("policy: oracle"),
        "{:?}",
        about.texts
    );
    assert!(!entities.contains_key("z/mu"), "the oracle has no latent");

    let frames = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        std::fs::File::open(&gif).unwrap(),
    ))
    .unwrap();
    use image::AnimationDecoder;
    assert_eq!(frames.into_frames().count(), steps + 1);
}

#[test]
fn an_agent_rollout_records_its_latent_and_distributions() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("agent.rrd");
    run_ok(
        groot()
            .arg("rollout")
            .arg("--ckpt")
            .arg(demo_run())
            .args([
                "--text",
                "push the red moon to the blue cube",
                "--seed",
                "1",
                "--family",
                "separate",
            ])
            .arg("--rrd")
            .arg(&rrd),
    );
    let entities = read_rrd(&rrd);
    let agent = Agent::load(&demo_run()).unwrap();
    let z = agent
        .encode_text("push the red moon to the blue cube")
        .unwrap();
    assert_eq!(entities["z/mu"].steps, vec![-1]);
    assert!(entities["instruction"].texts[0].contains("text: push the red moon to the blue cube"));
    let frames = entities["observation"].steps.len();
    assert_eq!(entities["action_probs/x"].steps.len(), frames - 1);
    assert!(z.mu.len() == agent.config().z_dim);
}

fn setup(instruction: Instruction, oracle: bool) -> Setup {
    Setup {
        seed: 5,
        family: Family::BlockToAbsoluteLocation,
        instruction,
        oracle,
    }
}

#[test]
fn a_session_records_one_more_frame_than_steps_and_normalised_distributions() {
    let agent = Agent::load(&demo_run()).unwrap();
    let mut session =
        Session::start(Some(&agent), &setup(Instruction::TaskSentence, false)).unwrap();
    for _ in 0..12 {
        session.step().unwrap();
    }
    let r = session.record();
    assert_eq!(r.frames.len(), r.steps.len() + 1);
    assert_eq!(r.states.len(), r.frames.len());
    assert_eq!(
        r.header.instruction,
        format!("text: {}", r.header.task_sentence)
    );
    let z = agent.encode_text(&r.header.task_sentence).unwrap();
    assert_eq!(
        r.header.z.as_ref().unwrap().0,
        z.mu,
        "the agent acts on the sentence's mean"
    );
    for s in &r.steps {
        for axis in &s.probs {
            assert!((axis.iter().sum::<f32>() - 1.0).abs() < 1e-4);
        }
    }
    // The same setup replays the same episode.
    let mut again = Session::start(Some(&agent), &setup(Instruction::TaskSentence, false)).unwrap();
    again.run(|r| r.steps.len() < 12).unwrap();
    assert_eq!(again.record().steps, r.steps);
    assert_eq!(again.record().frames, r.frames);
}

#[test]
fn the_oracle_needs_no_checkpoint_and_its_distribution_is_one_hot_at_its_action() {
    let mut session = Session::start(None, &setup(Instruction::TaskSentence, true)).unwrap();
    session.run(|_| true).unwrap();
    let r = session.record();
    assert!(r.done && r.success(), "the oracle solves seed 5");
    assert!(r.header.z.is_none());
    let bins = r.header.bins;
    for s in &r.steps {
        for axis in 0..2 {
            let p = &s.probs[axis];
            assert_eq!(p.iter().filter(|v| **v == 1.0).count(), 1);
            assert_eq!(p[bins.index(s.action[axis])], 1.0);
        }
    }
    assert!(
        r.distance(r.steps.len()) < r.distance(0),
        "the block ends nearer the goal"
    );
    assert!(
        Session::start(None, &setup(Instruction::TaskSentence, false)).is_err(),
        "the agent needs a checkpoint"
    );
}

#[test]
fn rollout_rejects_bad_arguments_in_one_line() {
    let cases: [&[&str]; 3] = [
        &["rollout", "--policy", "oracle"],
        &[
            "rollout", "--policy", "oracle", "--family", "stacking", "--rrd", "x.rrd",
        ],
        &["rollout", "--ckpt", "/nonexistent/run", "--rrd", "x.rrd"],
    ];
    for args in cases {
        let out = groot().args(args).output().unwrap();
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
    }
}
