//! Rolling the agent out in the tabletop: one episode under a given latent, step by step.

use crate::env::tabletop::Tabletop;
use crate::env::{Environment, Frame};
use crate::model::Agent;
use crate::model::agent::{ActionDistribution, Decoding};

/// What happened at one step of a rollout.
#[derive(Clone, Debug)]
pub struct Step {
    /// The observation the agent acted on.
    pub observation: Frame,
    /// pi(. | o_<=t, z) at that observation.
    pub distribution: ActionDistribution,
    /// The action taken (the mode of each axis).
    pub action: [f32; 2],
    /// Whether the task was solved after the action.
    pub success: bool,
    /// Distance to the goal after the action.
    pub distance: f32,
}

/// A whole rollout.
#[derive(Clone, Debug)]
pub struct Rollout {
    /// The steps, in order (empty unless recorded).
    pub steps: Vec<Step>,
    /// Whether the episode succeeded within its step limit.
    pub success: bool,
    /// Actions taken.
    pub length: usize,
}

/// Acts in `env` (already reset, with `first` its observation) under `z` until the episode
/// ends or `max_steps` actions, keeping every step when `record`.
pub fn rollout(
    agent: &mut Agent,
    env: &mut Tabletop,
    first: Frame,
    z: &[f32],
    max_steps: usize,
    record: bool,
) -> anyhow::Result<Rollout> {
    agent.reset(z)?;
    let mut observation = first;
    let mut steps = Vec::new();
    for t in 0..max_steps {
        let distribution = agent.step(&observation)?;
        let action = distribution.mode();
        let transition = env.step(&action);
        let outcome = transition.outcome;
        if record {
            steps.push(Step {
                observation: std::mem::replace(&mut observation, transition.observation),
                distribution,
                action,
                success: outcome.success,
                distance: env.distance_to_goal(),
            });
        } else {
            observation = transition.observation;
        }
        if outcome.done {
            return Ok(Rollout {
                steps,
                success: outcome.success,
                length: t + 1,
            });
        }
    }
    Ok(Rollout {
        steps,
        success: env.success(),
        length: max_steps,
    })
}

/// Rolls out one episode per environment together without recording, the action read off pi
/// by `decoding` (greedy, as [`rollout`], with [`Decoding::Mode`]): one batched policy step
/// for all the episodes still running, each with its own z. Returns each episode's success.
pub fn rollout_lanes(
    agent: &Agent,
    envs: &mut [Tabletop],
    firsts: Vec<Frame>,
    zs: &[Vec<f32>],
    max_steps: usize,
    decoding: Decoding,
    on_done: &(dyn Fn() + Sync),
) -> anyhow::Result<Vec<bool>> {
    anyhow::ensure!(
        envs.len() == firsts.len() && envs.len() == zs.len(),
        "one first frame and one z per environment"
    );
    let mut lanes = agent.lanes(zs)?;
    let mut success = vec![false; envs.len()];
    // Running episodes (environment index) and their current observations.
    let mut running: Vec<usize> = (0..envs.len()).collect();
    let mut observations = firsts;
    for _ in 0..max_steps {
        let frames: Vec<&Frame> = observations.iter().collect();
        let distributions = lanes.step(&frames)?;
        let (mut kept, mut next) = (Vec::new(), Vec::new());
        for (lane, (&e, distribution)) in running.iter().zip(distributions).enumerate() {
            let transition = envs[e].step(&distribution.decode(decoding));
            if transition.outcome.done {
                success[e] = transition.outcome.success;
                on_done();
            } else {
                kept.push(lane);
                next.push(transition.observation);
            }
        }
        running = kept.iter().map(|&lane| running[lane]).collect();
        if running.is_empty() {
            return Ok(success);
        }
        lanes.keep(&kept);
        observations = next;
    }
    for &e in &running {
        success[e] = envs[e].success();
        on_done();
    }
    Ok(success)
}
