//! Evaluation (DESIGN §6): success within 200 steps per task family, with the instruction
//! given as a generated sentence or as a reference video (an oracle demonstration of the same
//! task from another layout), on seeded layouts disjoint from the training data's.

pub mod rollout;

use serde::{Deserialize, Serialize};

use crate::env::tabletop::oracle::{Oracle, OracleConfig, per_family_episode};
use crate::env::tabletop::tasks::Family;
use crate::env::tabletop::{MAX_STEPS, Tabletop, TabletopConfig, TaskSpec};
use crate::env::{Environment, Frame};
use crate::model::Agent;
use crate::seed::{derive, mix};

pub use rollout::{Rollout, Step, rollout};

/// Seed stream of evaluation layouts (training episodes use `derive(seed, index, attempt)`).
const STREAM_EVAL: u64 = 0x0e7a_1000;
/// Seed stream of the reference videos' layouts.
const STREAM_REFERENCE: u64 = 0x0e7a_2000;
/// Reference layouts tried before giving up on a task the oracle cannot demonstrate.
const REFERENCE_ATTEMPTS: u64 = 16;

/// How the instruction is given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InstructionKind {
    /// The task's generated sentence, through e(z|w).
    Text,
    /// An oracle demonstration of the same task in another layout, through e(z|o_1:N).
    Video,
}

/// Episodes solved out of episodes run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Score {
    /// Episodes solved within the step limit.
    pub successes: usize,
    /// Episodes run.
    pub episodes: usize,
}

impl Score {
    /// Success rate in [0, 1].
    pub fn rate(&self) -> f64 {
        self.successes as f64 / self.episodes.max(1) as f64
    }

    /// Binomial standard error of the rate.
    pub fn standard_error(&self) -> f64 {
        let p = self.rate();
        (p * (1.0 - p) / self.episodes.max(1) as f64).sqrt()
    }
}

/// Success of one family.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FamilyResult {
    /// The family.
    pub family: Family,
    /// Its score.
    #[serde(flatten)]
    pub score: Score,
}

/// The environment seed of evaluation episode `index` of `family`.
pub fn eval_seed(seed: u64, family: Family, index: usize) -> u64 {
    derive(derive(seed, STREAM_EVAL, 0), family as u64, index as u64)
}

/// Rolls out `episodes` per family under `kind` instructions, in parallel; `progress` is
/// called after each episode.
pub fn evaluate(
    agent: &Agent,
    tabletop: &TabletopConfig,
    kind: InstructionKind,
    families: &[Family],
    episodes: usize,
    seed: u64,
    progress: &(dyn Fn() + Sync),
) -> anyhow::Result<Vec<FamilyResult>> {
    Tabletop::new(tabletop.clone())?;
    let outcomes = per_family_episode(
        families,
        episodes,
        || {
            (
                agent.clone(),
                Tabletop::new(tabletop.clone()).expect("checked above"),
            )
        },
        |(agent, env), family, index| {
            let success = episode(agent, env, kind, family, eval_seed(seed, family, index))?;
            progress();
            Ok(success)
        },
    )?;
    Ok(families
        .iter()
        .map(|&family| {
            let mine: Vec<bool> = outcomes
                .iter()
                .filter(|(f, _)| *f == family)
                .map(|(_, s)| *s)
                .collect();
            let score = Score {
                successes: mine.iter().filter(|s| **s).count(),
                episodes: mine.len(),
            };
            FamilyResult { family, score }
        })
        .collect())
}

/// One evaluation episode: reset, instruct, roll out.
fn episode(
    agent: &mut Agent,
    env: &mut Tabletop,
    kind: InstructionKind,
    family: Family,
    seed: u64,
) -> anyhow::Result<bool> {
    let first = env.reset(seed, TaskSpec::Family(family))?;
    let latent = match kind {
        InstructionKind::Text => agent.encode_text(env.instruction())?,
        InstructionKind::Video => {
            let mut reference = Tabletop::new(env.config().clone())?;
            let video = reference_video(&mut reference, TaskSpec::Exact(env.task().clone()), seed)?;
            agent.encode_video(&video)?
        }
    };
    Ok(rollout(agent, env, first, &latent.mu, MAX_STEPS, false)?.success)
}

/// An oracle demonstration of `task` from a layout other than the evaluation one.
pub fn reference_video(
    env: &mut Tabletop,
    task: TaskSpec,
    seed: u64,
) -> anyhow::Result<Vec<Frame>> {
    for attempt in 0..REFERENCE_ATTEMPTS {
        let layout = derive(seed, STREAM_REFERENCE, attempt);
        let mut frames = vec![env.reset(layout, task.clone())?];
        let mut oracle = Oracle::new(OracleConfig::default(), mix(layout));
        loop {
            let action = oracle.act(env);
            let transition = env.step(&action);
            frames.push(transition.observation);
            if transition.outcome.done {
                if transition.outcome.success {
                    return Ok(frames);
                }
                break;
            }
        }
    }
    anyhow::bail!(
        "the oracle could not demonstrate {:?} in {REFERENCE_ATTEMPTS} layouts",
        task
    )
}

/// All families' successes over all their episodes.
pub fn overall(results: &[FamilyResult]) -> Score {
    Score {
        successes: results.iter().map(|r| r.score.successes).sum(),
        episodes: results.iter().map(|r| r.score.episodes).sum(),
    }
}
