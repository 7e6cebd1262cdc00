//! Reference videos: oracle demonstrations that show an evaluation episode's task plainly
//! being done, in a layout other than the episode's.
//!
//! A reference starts from a layout on which the task is a valid start and, for separate,
//! its block touches the blocks it is to leave ([`plainly_posed`]); the demonstration is kept
//! when the oracle solves the task, moves its block clearly and shoves no other block
//! ([`Demonstration::plainly_done`]). Otherwise the next layout is drawn. Only the reference
//! layouts are filtered so: the evaluation episodes' resets stay Language Table's.
//!
//! Two sources, both deterministic:
//! - *random*: layouts drawn from seeds derived from the evaluation episode's seed, so every
//!   episode sees a fresh layout;
//! - *curated*: the paper's protocol of a small fixed reference set per family (its table 6
//!   and appendix). Language Table's tasks are parameterised (which block, which target), so a
//!   fixed video per family could not name the episode's block. Here the set is five fixed
//!   *layouts* per family, listed in `assets/references/tabletop.json`, and the reference is
//!   the oracle demonstrating the episode's exact task ([`TaskSpec::Exact`]) on one of them:
//!   episode `i` starts at curated layout `i mod 5` and falls back to the next when the task
//!   cannot be posed there (it is already done, its target is off the board, or for separate
//!   its block does not touch the blocks to leave) or is not plainly done. A task that fits
//!   none of the five is posed on the next layouts drawn from the curated seeds, in the same
//!   order, so its reference is still fixed whatever the evaluation seed. Each curated layout
//!   was chosen by [`curate`]: the task Language Table poses on it is plainly done.

use std::collections::BTreeMap;
use std::ops::Range;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::env::tabletop::blocks::BlockSet;
use crate::env::tabletop::oracle::{Oracle, OracleConfig};
use crate::env::tabletop::physics::{Physics, SimState};
use crate::env::tabletop::reset::sample_layout;
use crate::env::tabletop::scene::Scene;
use crate::env::tabletop::tasks::{Family, Objective, Separate, Task};
use crate::env::tabletop::{Tabletop, TabletopState, TaskSpec};
use crate::env::{Environment, Frame};
use crate::seed::derive;

/// Seed stream of the random reference videos' layouts.
const STREAM_REFERENCE: u64 = 0x0e7a_2000;
/// Seed stream of the reference demonstrations' oracle noise.
const STREAM_ORACLE: u64 = 0x0e7a_3000;
/// Layout seeds tried before giving up on a task the oracle cannot demonstrate plainly.
const REFERENCE_ATTEMPTS: u64 = 8;
/// Layouts drawn from one seed before trying the next seed (the environment's reset draws
/// as many).
const DRAWS_PER_SEED: usize = 10_000;
/// Demonstrations tried on the layouts of one seed before trying the next seed.
const DEMOS_PER_SEED: usize = 4;
/// For separate, the block's centre is at most this far from the nearest block it is to
/// leave, metres. Two blocks' half-footprints add up to 0.04-0.05 m, so this leaves a gap
/// of at most about 2 cm, two or three pixels at 64x64: the blocks read as one group.
/// Language Table calls blocks joined below 0.08 m
/// ([`JOINED_THRESHOLD`](crate::env::tabletop::tasks::separate::JOINED_THRESHOLD)), and
/// its separate episodes start the block 3.5-7.5 cm from the nearest.
pub const TOUCHING: f32 = 0.07;
/// For separate, the block's centre is at most this far from the centroid of the blocks to
/// leave, metres: inside the success ring (0.075-0.125 m), so the demonstration pushes the
/// block out of the group, never across the table towards it.
pub const INSIDE_GROUP: f32 = 0.075;
/// A reference moves its block at least this far, metres: three pixels at 64x64. Separate
/// sets the bound: its success ring starts 7.5 cm from the group, and a block touching a
/// neighbour sits 4-7 cm from it, so plain separations move it 1-4 cm (median 2.7 cm over
/// the oracle's demonstrations). The other families' demonstrations move their block 5-13
/// cm (median per family); 5% of them less than 3.5 cm.
pub const CLEAR_DISPLACEMENT: f32 = 0.02;
/// A reference moves every block its task does not name less than this, metres, so the
/// video shows one task and not a shove through the table (10-25% of the oracle's
/// demonstrations outside separate fail this).
pub const UNDISTURBED: f32 = 0.02;
/// Curated layouts per family.
pub const CURATED_PER_FAMILY: usize = 5;
/// The bundled curated reference set.
const CURATED_FILE: &str = include_str!("../../assets/references/tabletop.json");

/// Where reference videos come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum References {
    /// A fresh layout per evaluation episode.
    #[default]
    Random,
    /// Five fixed layouts per family (see the module's documentation).
    Curated,
}

/// Whether `task` shows plainly from this start: for separate, the block touches the group
/// it is to leave ([`TOUCHING`], [`INSIDE_GROUP`]); every other family's task is plain
/// wherever it is a valid start.
pub fn plainly_posed(task: &Task, scene: &Scene) -> bool {
    match task {
        Task::Separate(separate) => touches_group(separate, scene),
        _ => true,
    }
}

fn touches_group(task: &Separate, scene: &Scene) -> bool {
    let at = scene.position(task.block);
    let nearest = task
        .from
        .iter()
        .map(|b| scene.position(*b).distance(at))
        .fold(f32::INFINITY, f32::min);
    nearest < TOUCHING && task.centroid(scene).distance(at) < INSIDE_GROUP
}

/// An oracle demonstration, with what it did to the table.
#[derive(Clone, Debug)]
pub struct Demonstration {
    /// Every frame, the first layout's included.
    pub frames: Vec<Frame>,
    /// The simulator state of every frame (the first is the start).
    pub states: Vec<SimState>,
    /// The task demonstrated.
    pub task: Task,
    /// Whether the oracle solved it within the step limit.
    pub success: bool,
    /// How far the task's block moved, metres.
    pub displacement: f32,
    /// The largest distance any block the task does not name moved, metres.
    pub disturbed: f32,
}

impl Demonstration {
    /// Solved, the block clearly moved ([`CLEAR_DISPLACEMENT`]), and nothing else shoved
    /// ([`UNDISTURBED`]).
    pub fn plainly_done(&self) -> bool {
        self.success && self.displacement >= CLEAR_DISPLACEMENT && self.disturbed < UNDISTURBED
    }
}

/// The first plain demonstration of `spec` on the layouts drawn from `seed` whose draw
/// numbers are in `draws`: layouts are drawn as the environment's reset draws them (same
/// sampler, same rng order, so draw 0 is the layout `reset(seed, spec)` starts from when it
/// suits), kept when they are a valid and [plain](plainly_posed) start, and demonstrated until
/// one is [plainly done](Demonstration::plainly_done), at most [`DEMOS_PER_SEED`] of them.
fn demonstrate_plainly(
    env: &mut Tabletop,
    spec: &TaskSpec,
    seed: u64,
    draws: Range<usize>,
) -> Option<Demonstration> {
    let blocks = env.blocks();
    if let TaskSpec::Exact(task) = spec
        && task.blocks().iter().any(|b| !blocks.contains(b))
    {
        return None;
    }
    let physics = Physics::new(blocks);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut demonstrated = 0;
    for draw in 0..draws.end {
        let sim = sample_layout(blocks, &physics, &mut rng);
        if draw < draws.start {
            continue;
        }
        let scene = Scene::new(blocks, &sim);
        let task = match spec {
            TaskSpec::Family(family) => Task::sample(*family, &scene, &mut rng),
            TaskSpec::Exact(task) => task.valid_start(&scene).then(|| task.clone()),
        };
        let Some(task) = task.filter(|t| plainly_posed(t, &scene)) else {
            continue;
        };
        let instruction = task.instruction(blocks, &mut rng);
        env.restore(&TabletopState {
            start: sim.clone(),
            sim,
            task,
            instruction,
            steps: 0,
        });
        let first = env.render();
        let demo = demonstrate(env, first, derive(seed, STREAM_ORACLE, draw as u64));
        if demo.plainly_done() {
            return Some(demo);
        }
        demonstrated += 1;
        if demonstrated == DEMOS_PER_SEED {
            break;
        }
    }
    None
}

/// Lets the oracle (noise seeded by `seed`) act from the posed start to the episode's end.
fn demonstrate(env: &mut Tabletop, first: Frame, seed: u64) -> Demonstration {
    let start = env.save();
    let mut frames = vec![first];
    let mut states = vec![start.sim.clone()];
    let mut oracle = Oracle::new(OracleConfig::default(), seed);
    let success = loop {
        let transition = env.step(&oracle.act(env));
        frames.push(transition.observation);
        states.push(env.save().sim);
        if transition.outcome.done {
            break transition.outcome.success;
        }
    };
    let (task, blocks) = (env.task().clone(), env.blocks());
    let (now, then) = (env.scene(), Scene::new(blocks, &start.sim));
    let moved = |b| now.position(b).distance(then.position(b));
    let named = task.blocks();
    Demonstration {
        displacement: moved(task.moved_block()),
        disturbed: blocks
            .iter()
            .filter(|b| !named.contains(b))
            .map(|b| moved(*b))
            .fold(0.0, f32::max),
        frames,
        states,
        task,
        success,
    }
}

/// A plain oracle demonstration of `spec` on layouts drawn from seeds derived from `seed`
/// (the random references).
pub fn reference_video(
    env: &mut Tabletop,
    spec: TaskSpec,
    seed: u64,
) -> anyhow::Result<Vec<Frame>> {
    Ok(reference_demonstration(env, spec, seed)?.frames)
}

/// The demonstration [`reference_video`] shows, with its states and task.
pub fn reference_demonstration(
    env: &mut Tabletop,
    spec: TaskSpec,
    seed: u64,
) -> anyhow::Result<Demonstration> {
    for attempt in 0..REFERENCE_ATTEMPTS {
        let layout = derive(seed, STREAM_REFERENCE, attempt);
        if let Some(demo) = demonstrate_plainly(env, &spec, layout, 0..DRAWS_PER_SEED) {
            return Ok(demo);
        }
    }
    anyhow::bail!("the oracle could not demonstrate {spec:?} in {REFERENCE_ATTEMPTS} layouts")
}

/// One curated reference: a layout seed and the task Language Table poses on its layout,
/// which the oracle demonstrates plainly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CuratedReference {
    /// Seeds the layout (the first one drawn) and the oracle's noise.
    pub seed: u64,
    /// The family's task on that layout, as checked when it was chosen.
    pub task: Task,
}

/// The curated reference set: [`CURATED_PER_FAMILY`] layouts per family.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Curated {
    /// Why these, in words.
    pub about: String,
    /// The table they were drawn on.
    pub block_set: BlockSet,
    /// Per family, in the order episodes take them.
    pub families: BTreeMap<Family, Vec<CuratedReference>>,
}

impl Curated {
    /// The bundled set, `assets/references/tabletop.json`.
    pub fn bundled() -> anyhow::Result<Self> {
        Self::parse(CURATED_FILE)
            .map_err(|e| anyhow::anyhow!("assets/references/tabletop.json: {e:#}"))
    }

    /// Parses a set and checks it has [`CURATED_PER_FAMILY`] entries of the right family
    /// for every family.
    pub fn parse(json: &str) -> anyhow::Result<Self> {
        let set: Curated = serde_json::from_str(json)?;
        for family in Family::ALL {
            let entries = set.families.get(&family).map_or(&[][..], Vec::as_slice);
            anyhow::ensure!(
                entries.len() == CURATED_PER_FAMILY,
                "{family} has {} curated references, expected {CURATED_PER_FAMILY}",
                entries.len()
            );
            if let Some(e) = entries.iter().find(|e| e.task.family() != family) {
                anyhow::bail!(
                    "seed {} under {family} holds a {} task",
                    e.seed,
                    e.task.family()
                );
            }
        }
        Ok(set)
    }

    /// The reference for evaluation episode `index`, whose task is `task`: the oracle's
    /// demonstration of it on curated layout `index mod 5`, or the next that poses it (see
    /// the module's documentation).
    pub fn reference_video(
        &self,
        env: &mut Tabletop,
        task: &Task,
        index: usize,
    ) -> anyhow::Result<Vec<Frame>> {
        anyhow::ensure!(
            env.config().block_set == self.block_set,
            "the curated references are for the {} block set",
            format!("{:?}", self.block_set).to_lowercase()
        );
        let family = task.family();
        let entries = &self.families[&family];
        let order = (0..entries.len()).map(|k| &entries[(index + k) % entries.len()]);
        let spec = TaskSpec::Exact(task.clone());
        for draws in [0..1, 1..DRAWS_PER_SEED] {
            for entry in order.clone() {
                if let Some(demo) = demonstrate_plainly(env, &spec, entry.seed, draws.clone()) {
                    return Ok(demo.frames);
                }
            }
        }
        anyhow::bail!("the oracle could not demonstrate {task:?} from any curated {family} seed")
    }
}

/// The curated reference `seed` would give `family`: the task Language Table poses on the
/// first layout drawn from it, when the oracle demonstrates it plainly; `None` otherwise.
/// The bundled set is the first [`CURATED_PER_FAMILY`] seeds from 0 up that pass, per family.
pub fn curate(env: &mut Tabletop, family: Family, seed: u64) -> Option<CuratedReference> {
    let demo = demonstrate_plainly(env, &TaskSpec::Family(family), seed, 0..1)?;
    Some(CuratedReference {
        seed,
        task: demo.task,
    })
}
