//! Evaluation (docs/design.md §7.2): success within 200 steps per task family, with the instruction
//! given as a generated sentence, as a reference video (an oracle demonstration of the same
//! task in another layout, see [`references`]), or not at all (the prior e(z|o_1), the
//! no-instruction baseline), on seeded layouts disjoint from the training data's.

#[cfg(feature = "atari")]
pub mod atari;
pub mod references;
pub mod returns;
pub mod rollout;
pub mod stats;

use serde::{Deserialize, Serialize};

use crate::env::tabletop::tasks::Family;
use crate::env::tabletop::{MAX_STEPS, Tabletop, TabletopConfig, TaskSpec};
use crate::env::{Environment, Frame};
use crate::model::Agent;
use crate::model::agent::{Decoding, Latent};
use crate::seed::derive;
use rayon::prelude::*;

pub use references::{
    Curated, Demonstration, References, reference_demonstration, reference_video,
};
pub use rollout::{Rollout, Step, rollout, rollout_lanes};

/// Most episodes that step together in one batched policy forward.
const MAX_LANES: usize = 64;

/// Seed stream of evaluation layouts (training episodes use `derive(seed, index, attempt)`).
const STREAM_EVAL: u64 = 0x0e7a_1000;

/// How the instruction is given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InstructionKind {
    /// The task's generated sentence, through e(z|w).
    Text,
    /// An oracle demonstration of the same task in another layout, through e(z|o_1:N).
    Video,
    /// No instruction: the prior e(z|o_1) on the episode's first frame, the same encoder
    /// call as the KL term of L_dem.
    None,
}

impl InstructionKind {
    /// Every kind, in table order.
    pub const ALL: [InstructionKind; 3] = [Self::Text, Self::Video, Self::None];

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Text => "text",
            Self::Video => "video",
            Self::None => "none",
        }
    }
}

/// One column of a success table: how episodes are instructed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Condition {
    /// The instruction's modality.
    pub kind: InstructionKind,
    /// Where reference videos come from (only read for [`InstructionKind::Video`]).
    pub references: References,
}

impl Condition {
    /// `text`, `video`, `video_curated` or `none`: the column's name in tables and JSON.
    pub fn name(&self) -> &'static str {
        match (self.kind, self.references) {
            (InstructionKind::Video, References::Curated) => "video_curated",
            (kind, _) => kind.name(),
        }
    }
}

/// A condition ready to instruct episodes, with the curated set loaded when it needs one.
pub struct Instructor {
    condition: Condition,
    curated: Option<Curated>,
}

impl Instructor {
    /// Loads what `condition` needs.
    pub fn new(condition: Condition) -> anyhow::Result<Self> {
        let curated = (condition.kind == InstructionKind::Video
            && condition.references == References::Curated)
            .then(Curated::bundled)
            .transpose()?;
        Ok(Self { condition, curated })
    }

    /// The latent evaluation episode `index` (environment seed `seed`) acts on; `env` holds
    /// the episode as reset, `first` its frame, and `reference` is a spare environment of
    /// the same configuration for drawing reference videos.
    pub fn latent(
        &self,
        agent: &Agent,
        env: &Tabletop,
        first: &Frame,
        reference: &mut Tabletop,
        (index, seed): (usize, u64),
    ) -> anyhow::Result<Latent> {
        match self.condition.kind {
            InstructionKind::Text => agent.encode_text(env.instruction()),
            // The whole demonstration: the encoder picks the frames it was trained on.
            InstructionKind::Video => {
                let video = match &self.curated {
                    Some(curated) => curated.reference_video(reference, env.task(), index)?,
                    None => reference_video(reference, TaskSpec::Exact(env.task().clone()), seed)?,
                };
                agent.encode_video(&video)
            }
            InstructionKind::None => agent.encode_prior(first),
        }
    }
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
    /// Episodes whose most-moved block is the one the task names (see
    /// [`moved_the_named_block`]), as a score: whether the agent picked out the block.
    pub named: Score,
}

/// A block counts as moved by more than this, metres.
pub const MOVED: f32 = 0.02;

/// Whether the block the episode so far moved most, by more than [`MOVED`], is the one its
/// task names (a block picked at random would be 1 time in 8).
pub fn moved_the_named_block(env: &Tabletop) -> bool {
    use crate::env::tabletop::tasks::Objective;
    let state = env.save();
    let Some((most, by)) = state.sim.most_moved_since(&state.start) else {
        return false;
    };
    let named = env
        .blocks()
        .iter()
        .position(|b| *b == env.task().moved_block());
    by > MOVED && Some(most) == named
}

/// The environment seed of evaluation episode `index` of `family`.
pub fn eval_seed(seed: u64, family: Family, index: usize) -> u64 {
    derive(derive(seed, STREAM_EVAL, 0), family as u64, index as u64)
}

/// Rolls out `episodes` per family under `condition`, in parallel, `lanes` episodes at a time
/// through one batched policy step (0: chosen from the job count), each action read off pi by
/// `decoding`; `progress` is called after each episode.
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    agent: &Agent,
    tabletop: &TabletopConfig,
    condition: Condition,
    families: &[Family],
    episodes: usize,
    seed: u64,
    lanes: usize,
    decoding: Decoding,
    progress: &(dyn Fn() + Sync),
) -> anyhow::Result<Vec<FamilyResult>> {
    Tabletop::new(tabletop.clone())?;
    let instructor = Instructor::new(condition)?;
    let jobs: Vec<(Family, usize)> = families
        .iter()
        .flat_map(|&f| (0..episodes).map(move |i| (f, i)))
        .collect();
    // Enough lanes per chunk to batch the policy, enough chunks to keep every core busy.
    let lanes = match lanes {
        0 => jobs
            .len()
            .div_ceil(2 * rayon::current_num_threads())
            .clamp(1, MAX_LANES),
        n => n,
    };
    let chunks: Vec<Vec<(Family, usize)>> = jobs.chunks(lanes).map(<[_]>::to_vec).collect();
    let scored: Vec<Vec<(bool, bool)>> = chunks
        .par_iter()
        .map(|chunk| {
            let env = || Tabletop::new(tabletop.clone()).expect("checked above");
            let (mut envs, mut reference) = (Vec::new(), env());
            let (mut firsts, mut zs) = (Vec::new(), Vec::new());
            for &(family, index) in chunk {
                let mut e = env();
                let seed = eval_seed(seed, family, index);
                let first = e.reset(seed, TaskSpec::Family(family))?;
                let latent = instructor.latent(agent, &e, &first, &mut reference, (index, seed))?;
                zs.push(latent.mu);
                firsts.push(first);
                envs.push(e);
            }
            let success =
                rollout_lanes(agent, &mut envs, firsts, &zs, MAX_STEPS, decoding, progress)?;
            Ok(success
                .into_iter()
                .zip(&envs)
                .map(|(s, e)| (s, moved_the_named_block(e)))
                .collect())
        })
        .collect::<anyhow::Result<_>>()?;
    let outcomes: Vec<(Family, (bool, bool))> = jobs
        .iter()
        .map(|&(f, _)| f)
        .zip(scored.into_iter().flatten())
        .collect();
    Ok(families
        .iter()
        .map(|&family| {
            let mine: Vec<(bool, bool)> = outcomes
                .iter()
                .filter(|(f, _)| *f == family)
                .map(|(_, s)| *s)
                .collect();
            let count = |pick: fn(&(bool, bool)) -> bool| Score {
                successes: mine.iter().filter(|o| pick(o)).count(),
                episodes: mine.len(),
            };
            FamilyResult {
                family,
                score: count(|o| o.0),
                named: count(|o| o.1),
            }
        })
        .collect())
}

/// All families' successes over all their episodes.
pub fn overall(results: &[FamilyResult]) -> Score {
    Score {
        successes: results.iter().map(|r| r.score.successes).sum(),
        episodes: results.iter().map(|r| r.score.episodes).sum(),
    }
}

/// All families' named-block episodes over all their episodes.
pub fn overall_named(results: &[FamilyResult]) -> Score {
    Score {
        successes: results.iter().map(|r| r.named.successes).sum(),
        episodes: results.iter().map(|r| r.named.episodes).sum(),
    }
}

/// A success rate over one or more seeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Mean of the seeds' rates.
    pub mean: f64,
    /// Standard error of that mean: the spread of the seeds' rates over the square root of
    /// their number; with one seed, the binomial standard error of its rate.
    pub standard_error: f64,
    /// Each seed's rate, in seed order.
    pub rates: Vec<f64>,
    /// Successes over all seeds.
    pub successes: usize,
    /// Episodes over all seeds.
    pub episodes: usize,
}

impl Summary {
    /// Summarises one score per seed.
    pub fn of(scores: &[Score]) -> Self {
        let rates: Vec<f64> = scores.iter().map(Score::rate).collect();
        let n = rates.len().max(1) as f64;
        let mean = rates.iter().sum::<f64>() / n;
        let standard_error = match scores {
            [one] => one.standard_error(),
            _ => {
                let variance =
                    rates.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
                (variance / n).sqrt()
            }
        };
        Self {
            mean,
            standard_error,
            rates,
            successes: scores.iter().map(|s| s.successes).sum(),
            episodes: scores.iter().map(|s| s.episodes).sum(),
        }
    }
}

/// One condition's results over seeds, per family and overall.
#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    /// How episodes were instructed.
    pub condition: Condition,
    /// Per family, in the order evaluated.
    pub families: Vec<(Family, Summary)>,
    /// All families together, per seed, then across seeds.
    pub overall: Summary,
    /// The named-block rate per family (see [`moved_the_named_block`]).
    pub named: Vec<(Family, Summary)>,
    /// The named-block rate of all families together.
    pub named_overall: Summary,
}

impl Column {
    /// Summarises [`evaluate`]'s results for each seed (same families in each).
    pub fn of(condition: Condition, per_seed: &[Vec<FamilyResult>]) -> Self {
        let first = per_seed.first().map_or(&[][..], Vec::as_slice);
        let by_family = |score: fn(&FamilyResult) -> Score| -> Vec<(Family, Summary)> {
            first
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    let scores: Vec<Score> = per_seed.iter().map(|seed| score(&seed[i])).collect();
                    (r.family, Summary::of(&scores))
                })
                .collect()
        };
        let overall: Vec<Score> = per_seed.iter().map(|seed| overall(seed)).collect();
        let named: Vec<Score> = per_seed.iter().map(|seed| overall_named(seed)).collect();
        Self {
            condition,
            families: by_family(|r| r.score),
            overall: Summary::of(&overall),
            named: by_family(|r| r.named),
            named_overall: Summary::of(&named),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::tabletop::oracle::{Oracle, OracleConfig, run_episode};

    #[test]
    fn the_oracle_moves_the_named_block_and_a_fresh_layout_has_moved_none() {
        let mut env = Tabletop::new(TabletopConfig::default()).unwrap();
        let mut named = 0;
        for (i, family) in [
            Family::BlockToBlock,
            Family::BlockToAbsoluteLocation,
            Family::BlockToRelativeLocation,
        ]
        .into_iter()
        .enumerate()
        {
            env.reset(eval_seed(3, family, i), TaskSpec::Family(family))
                .unwrap();
            assert!(
                !moved_the_named_block(&env),
                "{family}: nothing has moved yet"
            );
            let (solved, _) = run_episode(
                &mut env,
                &mut Oracle::new(OracleConfig::default(), i as u64),
            );
            named += usize::from(solved && moved_the_named_block(&env));
        }
        assert_eq!(
            named, 3,
            "the oracle moved the named block most in every solved episode"
        );
    }
}
