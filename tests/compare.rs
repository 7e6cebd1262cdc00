//! A/B rollouts: two checkpoints on one episode, in process, from the command line, and in
//! the Rerun recording.

use groot::compare::{Pair, first_divergence};
use groot::session::{Instruction, Setup};
use groot_core::env::tabletop::tasks::Family;
use groot_core::model::Agent;

mod common;
use common::{changed_demo_run, demo_run, groot_command as groot, read_rrd, run_ok};

fn setup(instruction: Instruction) -> Setup {
    Setup {
        seed: 2,
        family: Family::BlockToBlock,
        instruction,
        oracle: false,
    }
}

#[test]
fn an_ab_rollout_of_one_run_against_itself_is_identical_step_for_step() {
    let agent = Agent::load(&demo_run()).unwrap();
    let mut pair = Pair::start(&agent, &agent, &setup(Instruction::Demonstration)).unwrap();
    pair.run().unwrap();
    let (a, b) = (pair.a.record(), pair.b.record());
    assert!(a.done && b.done);
    assert_eq!(a.steps, b.steps);
    assert_eq!(a.frames, b.frames);
    assert_eq!(
        a.header.reference.as_ref().unwrap().frames,
        b.header.reference.as_ref().unwrap().frames
    );
    assert_eq!(pair.divergence(), None);

    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("ab.rrd");
    let said = run_ok(
        groot()
            .args(["rollout", "--ckpt"])
            .arg(demo_run())
            .arg("--ckpt")
            .arg(demo_run())
            .args(["--seed", "2", "--rrd"])
            .arg(&rrd),
    );
    assert!(said.contains("never differ"), "{said}");
    let entities = read_rrd(&rrd);
    for name in ["observation", "action/x", "action/y", "distance"] {
        let (ea, eb) = (
            &entities[&format!("a/{name}")],
            &entities[&format!("b/{name}")],
        );
        assert_eq!(ea.steps, eb.steps, "{name}");
        assert_eq!(ea.scalars, eb.scalars, "{name}");
    }
    assert!(entities["divergence"].texts[0].contains("never differ"));
}

#[test]
fn two_runs_that_differ_part_where_their_actions_do_and_the_recording_has_both_trees() {
    let dir = tempfile::tempdir().unwrap();
    let changed = changed_demo_run(dir.path());
    let (a, b) = (
        Agent::load(&demo_run()).unwrap(),
        Agent::load(&changed).unwrap(),
    );
    let mut pair = Pair::start(&a, &b, &setup(Instruction::TaskSentence)).unwrap();
    pair.run().unwrap();
    let (ra, rb) = (pair.a.record(), pair.b.record());
    let d = pair.divergence().expect("two different policies part");
    let width = 2.0 * ra.header.bins.range / (ra.header.bins.count - 1) as f32;
    assert_eq!(ra.frames[0], rb.frames[0], "one layout");
    for t in 0..d {
        let gap = (0..2).map(|k| (ra.steps[t].action[k] - rb.steps[t].action[k]).abs());
        assert!(
            gap.fold(0.0, f32::max) <= 1.5 * width,
            "within a bin at step {t}"
        );
    }
    let (sa, sb) = (ra.steps.get(d), rb.steps.get(d));
    let parted = match (sa, sb) {
        (Some(x), Some(y)) => (0..2).any(|k| (x.action[k] - y.action[k]).abs() > 1.5 * width),
        _ => true,
    };
    assert!(parted, "their actions differ at step {d}");
    assert_eq!(first_divergence(rb, ra), Some(d), "symmetric");

    let rrd = dir.path().join("ab.rrd");
    let gif = dir.path().join("ab.gif");
    let said = run_ok(
        groot()
            .args(["rollout", "--ckpt"])
            .arg(demo_run())
            .arg("--ckpt")
            .arg(&changed)
            .args(["--seed", "2", "--family", "block_to_block", "--rrd"])
            .arg(&rrd)
            .arg("--gif")
            .arg(&gif),
    );
    assert!(
        said.contains(&format!("first differ by more than a bin at step {d}")),
        "{said}"
    );
    let entities = read_rrd(&rrd);
    assert_eq!(entities["run/observation"].steps.len(), ra.frames.len());
    assert_eq!(entities["changed/observation"].steps.len(), rb.frames.len());
    assert!(entities["divergence"].texts[0].contains(&format!("step {d}")));
    let frames = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        std::fs::File::open(&gif).unwrap(),
    ))
    .unwrap();
    let count = image::AnimationDecoder::into_frames(frames).count();
    assert_eq!(
        count,
        ra.frames.len().max(rb.frames.len()),
        "one GIF frame per step"
    );
}

#[test]
fn an_ab_rollout_refuses_the_oracle_and_a_third_run_in_one_line() {
    for args in [vec!["--policy", "oracle"], vec!["--ckpt", "x"]] {
        let out = groot()
            .args(["rollout", "--ckpt"])
            .arg(demo_run())
            .arg("--ckpt")
            .arg(demo_run())
            .args(&args)
            .args(["--gif", "never.gif"])
            .output()
            .unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains("A/B"), "{err}");
    }
}
