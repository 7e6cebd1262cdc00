//! `groot rollout`, the rollout session behind it and the panel, and the Rerun recordings:
//! what a recording holds is read back with the rerun crate.

use std::path::{Path, PathBuf};

use groot::session::{Blend, Instruction, Session, Setup, mean_blend, mixture_sample};
use groot_core::env::tabletop::tasks::Family;
use groot_core::model::Agent;

mod common;
use common::{groot_command as groot, read_rrd, run_ok, viewer};

fn demo_run() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo/run")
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

fn blend(towards: Instruction, alpha: f32, sample: Option<u64>) -> Blend {
    Blend {
        towards,
        alpha,
        sample,
    }
}

#[test]
fn steering_goes_back_to_the_step_and_acts_on_the_blended_latent_from_there() {
    let agent = Agent::load(&demo_run()).unwrap();
    let start = |i| Session::start(Some(&agent), &setup(i, false)).unwrap();
    let other = "push the blue cube to the top left corner".to_string();
    let mut plain = start(Instruction::TaskSentence);
    plain.run(|r| r.steps.len() < 12).unwrap();
    // Steering with none of the other instruction changes nothing: the steps after the
    // steer are recomputed from the restored table and come out the same.
    let mut session = start(Instruction::TaskSentence);
    session.run(|r| r.steps.len() < 12).unwrap();
    let steer = session
        .steer(5, &blend(Instruction::Text(other.clone()), 0.0, None))
        .unwrap();
    assert_eq!(
        (steer.from, steer.z.clone()),
        (5, plain.record().header.z.clone().unwrap().0)
    );
    assert_eq!(
        session.record().steps.len(),
        5,
        "the steps after the steer are dropped"
    );
    assert_eq!(session.record().frames.len(), 6);
    session.run(|r| r.steps.len() < 12).unwrap();
    assert_eq!(session.record().steps, plain.record().steps);
    assert_eq!(session.record().frames, plain.record().frames);
    // All the way to another sentence from the first step is that sentence's rollout.
    let mut typed = start(Instruction::Text(other.clone()));
    typed.run(|r| r.steps.len() < 12).unwrap();
    let mut steered = start(Instruction::TaskSentence);
    steered.run(|r| r.steps.len() < 3).unwrap();
    steered
        .steer(0, &blend(Instruction::Text(other.clone()), 1.0, None))
        .unwrap();
    steered.run(|r| r.steps.len() < 12).unwrap();
    assert_eq!(steered.record().steps, typed.record().steps);
    assert_eq!(
        steered.record().instruction_at(7),
        steered.record().steers[0].said
    );
    assert!(steered.record().instruction_at(7).contains(&other));
    // Halfway: the mean of the two means, in force from the steer on, said so.
    let a = agent
        .encode_text(&plain.record().header.task_sentence)
        .unwrap();
    let b = agent.encode_text(&other).unwrap();
    let mut half = start(Instruction::TaskSentence);
    half.run(|r| r.steps.len() < 4).unwrap();
    let steer = half
        .steer(4, &blend(Instruction::Text(other.clone()), 0.5, None))
        .unwrap()
        .clone();
    for k in 0..a.mu.len() {
        assert!((steer.z[k] - (a.mu[k] + b.mu[k]) / 2.0).abs() < 1e-6);
    }
    assert!(
        steer.said.starts_with("50% text: ") && steer.said.contains(&format!("50% text: {other}"))
    );
    assert_eq!(
        half.record().instruction_at(3),
        half.record().header.instruction
    );
    // Steps not reached yet, and blends outside 0..=1, are refused.
    assert!(
        half.steer(9, &blend(Instruction::TaskSentence, 0.5, None))
            .is_err()
    );
    assert!(
        half.steer(2, &blend(Instruction::TaskSentence, 1.5, None))
            .is_err()
    );
}

#[test]
fn blends_and_mixture_samples_come_from_the_two_latents() {
    use groot_core::model::agent::Latent;
    let a = Latent {
        mu: vec![0.0, 10.0],
        log_var: vec![-8.0, -8.0],
    };
    let b = Latent {
        mu: vec![4.0, -2.0],
        log_var: vec![-8.0, -8.0],
    };
    assert_eq!(mean_blend(&a, &b, 0.25), vec![1.0, 7.0]);
    let near = |z: &[f32], l: &Latent| z.iter().zip(&l.mu).all(|(x, m)| (x - m).abs() < 0.1);
    let draws: Vec<Vec<f32>> = (0..200)
        .map(|seed| mixture_sample(&a, &b, 0.25, seed))
        .collect();
    assert!(
        draws.iter().all(|z| near(z, &a) || near(z, &b)),
        "each draw is from one component"
    );
    let from_b = draws.iter().filter(|z| near(z, &b)).count();
    assert!(
        (30..=70).contains(&from_b),
        "{from_b} of 200 draws from the weight-0.25 component"
    );
    assert!(
        draws.iter().all(|z| z != &a.mu && z != &b.mu),
        "draws are not the means"
    );
    assert_eq!(
        mixture_sample(&a, &b, 0.25, 7),
        mixture_sample(&a, &b, 0.25, 7)
    );
    assert!((0..50).all(|seed| near(&mixture_sample(&a, &b, 0.0, seed), &a)));
}

#[test]
fn rollout_connect_streams_every_step_to_a_running_viewer() {
    let viewer = viewer();
    let gif = tempfile::tempdir().unwrap();
    let episode = [
        "rollout", "--policy", "oracle", "--family", "separate", "--seed", "2",
    ];
    let out = run_ok(groot().args(episode).args([
        "--connect",
        &viewer.addr.to_string(),
        "--gif",
        &gif.path().join("a.gif").display().to_string(),
    ]));
    let steps = common::number_after(&out, " after ");
    let got = viewer.entities(|e| e.get("distance").is_some_and(|d| d.steps.len() >= steps));
    assert_eq!(
        got["observation"].steps,
        (0..=steps as i64).collect::<Vec<_>>()
    );
    assert_eq!(got["distance"].steps, (0..steps as i64).collect::<Vec<_>>());
    assert_eq!(got["action/x"].scalars.len(), steps);
    assert_eq!(
        *got["success"].scalars.last().unwrap(),
        1.0,
        "the oracle solves it: {out}"
    );
    assert!(got["instruction"].texts[0].contains("policy: oracle"));
    // The file export of the same episode has the same entities.
    let file = gif.path().join("a.rrd");
    run_ok(
        groot()
            .args(episode)
            .args(["--rrd", &file.display().to_string()]),
    );
    let written = read_rrd(&file);
    assert_eq!(
        written.keys().collect::<Vec<_>>(),
        got.keys().collect::<Vec<_>>()
    );
    assert_eq!(written["distance"].scalars, got["distance"].scalars);
}

#[test]
fn an_unreachable_viewer_is_a_one_line_error_at_once() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let start = std::time::Instant::now();
    let out = groot()
        .args([
            "rollout",
            "--policy",
            "oracle",
            "--connect",
            &format!("127.0.0.1:{port}"),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--connect") && err.contains("no Rerun viewer at 127.0.0.1"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(start.elapsed().as_secs() < 10);
}

#[test]
fn a_demonstration_is_kept_as_the_reference_beside_the_rollout_with_its_goal() {
    let agent = Agent::load(&demo_run()).unwrap();
    let mut session =
        Session::start(Some(&agent), &setup(Instruction::Demonstration, false)).unwrap();
    session.run(|r| r.steps.len() < 80).unwrap();
    let r = session.record();
    let reference = r
        .header
        .reference
        .as_ref()
        .expect("a video instruction has a reference");
    let n = reference.frames.len();
    assert!(r.header.instruction.contains(&format!("({n} frames)")));
    let staged = reference
        .staged
        .as_ref()
        .expect("a demonstration is staged");
    let (task, states) = (&staged.task, &staged.states);
    assert_eq!(states.len(), n);
    assert_eq!(task.family(), r.header.family);
    assert_eq!(
        (reference.index_at(3), reference.index_at(n + 50)),
        (3, n - 1)
    );
    // Its picture is the demonstration's own frame redrawn, with its goal region.
    let blocks = r.header.tabletop.block_set.blocks();
    let size = reference.frames[0].width;
    let mut renderer =
        groot_core::env::tabletop::render::Renderer::new(blocks, size, size).unwrap();
    let plain = renderer.render(&groot_core::env::tabletop::scene::Scene::new(
        blocks, &states[3],
    ));
    assert_eq!(plain, reference.frames[3], "the states are the frames'");
    assert_ne!(
        reference.picture(3, &mut renderer, blocks),
        plain,
        "the goal region is drawn"
    );
    // The GIF shows the reference beside every frame, and the recording logs it.
    let frames = groot::clip::rollout_frames(r, 2).unwrap();
    assert_eq!(frames[0].width(), 2 * 2 * size + 4);
    let dir = tempfile::tempdir().unwrap();
    groot::rrd::write(r, &dir.path().join("r.rrd")).unwrap();
    let logged = read_rrd(&dir.path().join("r.rrd"));
    assert_eq!(logged["reference"].steps.len(), r.frames.len());
    // Text instructions have none.
    let text = Session::start(Some(&agent), &setup(Instruction::TaskSentence, false)).unwrap();
    assert!(text.record().header.reference.is_none());
}

#[test]
fn a_dataset_episode_as_the_reference_keeps_its_task_and_states() {
    let agent = Agent::load(&demo_run()).unwrap();
    let data = demo_run().with_file_name("data");
    let video = groot::video::load(&PathBuf::from(format!("{}#3", data.display())), 64).unwrap();
    let episode = groot_core::data::Dataset::open(&data)
        .unwrap()
        .episode(3)
        .unwrap();
    let staging = video.staging.clone().expect("a dataset episode is staged");
    assert_eq!(staging.task, episode.record.task);
    assert_eq!(staging.states.len(), video.frames.len());
    let session = Session::start(Some(&agent), &setup(Instruction::Video(video), false)).unwrap();
    let reference = session.record().header.reference.clone().unwrap();
    assert_eq!(reference.staged.unwrap().task, episode.record.task);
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
