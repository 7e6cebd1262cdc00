//! One rollout as people watch it: a seeded tabletop episode, an instruction turned into z,
//! and a policy (the agent or the scripted oracle) stepped one action at a time, with every
//! step recorded. The inspector's rollout panel and `groot rollout` both drive this.

use anyhow::Context;
use groot_core::env::tabletop::blocks::Block;
use groot_core::env::tabletop::oracle::{Oracle, OracleConfig};
use groot_core::env::tabletop::physics::SimState;
use groot_core::env::tabletop::render::Renderer;
use groot_core::env::tabletop::scene::Scene;
use groot_core::env::tabletop::tasks::{Family, Objective, Task};
use groot_core::env::tabletop::{Tabletop, TabletopConfig, TabletopState, TaskSpec};
use groot_core::env::{Environment, Frame};
use groot_core::eval::{eval_seed, reference_demonstration};
use groot_core::model::Agent;
use groot_core::model::action::Bins;
use groot_core::model::agent::Latent;
use groot_core::seed::mix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::video::{Staging, Video};

/// How the agent is told what to do.
#[derive(Clone, Debug)]
pub enum Instruction {
    /// The episode's own generated sentence, through e(z|w).
    TaskSentence,
    /// A typed sentence, through e(z|w).
    Text(String),
    /// A reference video, through e(z|o_1:N).
    Video(Video),
    /// An oracle demonstration of this episode's task from another layout (what
    /// `groot eval --instruction video` gives), through e(z|o_1:N).
    Demonstration,
}

/// Everything that decides a rollout.
#[derive(Clone, Debug)]
pub struct Setup {
    /// Seeds the layout and the task, as evaluation episode `seed` of `family`.
    pub seed: u64,
    /// The task family.
    pub family: Family,
    /// What the agent is told (ignored by the oracle, which reads the task).
    pub instruction: Instruction,
    /// Act with the scripted oracle instead of the agent.
    pub oracle: bool,
}

/// What one step did.
#[derive(Clone, Debug, PartialEq)]
pub struct StepRecord {
    /// The action taken (each axis's most probable bin for the agent).
    pub action: [f32; 2],
    /// pi(. | o_<=t, z) per axis; for the oracle, one-hot at its action's bin.
    pub probs: Vec<Vec<f32>>,
    /// Whether the task was solved after the action.
    pub success: bool,
    /// Distance from the moved block to the goal after the action, metres.
    pub distance: f32,
}

/// What stays fixed through a rollout.
#[derive(Clone, Debug)]
pub struct Header {
    /// The setup's seed and family.
    pub seed: u64,
    /// The task family.
    pub family: Family,
    /// The task.
    pub task: Task,
    /// The task's generated sentence (what success is judged against).
    pub task_sentence: String,
    /// What the policy was told, in words ("text: push the ...", "video: a.gif (40 frames)").
    pub instruction: String,
    /// "agent" or "oracle".
    pub policy: String,
    /// The latent's mean and log-variance the agent acts on (none for the oracle).
    pub z: Option<(Vec<f32>, Vec<f32>)>,
    /// The tabletop it runs in.
    pub tabletop: TabletopConfig,
    /// The table at reset.
    pub start: SimState,
    /// Distance from the moved block to the goal at reset, metres.
    pub start_distance: f32,
    /// The action binning (for drawing the distribution).
    pub bins: Bins,
    /// The reference video the agent was shown, when its instruction is one.
    pub reference: Option<Reference>,
}

/// A reference video as the rollout shows it beside its own frames.
#[derive(Clone, Debug)]
pub struct Reference {
    /// Its frames, as the agent saw them.
    pub frames: Vec<Frame>,
    /// Its task and the state of every frame, when known (an oracle demonstration, a
    /// dataset episode), to redraw it large with its own goal region.
    pub staged: Option<Staging>,
}

impl Reference {
    /// The reference frame shown beside rollout observation `t`: the same step, held at
    /// its last frame once the reference has ended.
    pub fn index_at(&self, t: usize) -> usize {
        t.min(self.frames.len() - 1)
    }

    /// Reference frame [`Self::index_at`]`(t)`, redrawn by `renderer` (for `blocks`) with
    /// its task's goal region when it is staged, else as the agent saw it.
    pub fn picture(&self, t: usize, renderer: &mut Renderer, blocks: &[Block]) -> Frame {
        let k = self.index_at(t);
        let Some(s) = &self.staged else {
            return self.frames[k].clone();
        };
        let (now, start) = (
            Scene::new(blocks, &s.states[k]),
            Scene::new(blocks, &s.start),
        );
        renderer.render_annotated(&now, &s.task.region(&now, &start))
    }
}

/// A change of the agent's latent in the middle of an episode: from observation `from` on
/// it acts on `z`.
#[derive(Clone, Debug, PartialEq)]
pub struct Steer {
    /// The first observation acted on with `z`.
    pub from: usize,
    /// What z is, in words ("40% text: ... + 60% video: ...").
    pub said: String,
    /// The latent acted on.
    pub z: Vec<f32>,
}

/// What a steer moves the latent towards.
#[derive(Clone, Debug)]
pub struct Blend {
    /// The second instruction (the first is the episode's own).
    pub towards: Instruction,
    /// 0 keeps the episode's instruction, 1 is `towards` alone.
    pub alpha: f32,
    /// Draw z from the mixture (1 - alpha) e(z|first) + alpha e(z|towards) with this seed,
    /// instead of taking the blend of the two means.
    pub sample: Option<u64>,
}

/// A rollout so far: `frames[t]` and `states[t]` are observation t, `steps[t]` what was
/// done at it, so there is one more frame than steps.
#[derive(Clone, Debug)]
pub struct Record {
    /// What stays fixed.
    pub header: Header,
    /// Observations, as the policy saw them.
    pub frames: Vec<Frame>,
    /// Simulator states of the observations (to redraw them large).
    pub states: Vec<SimState>,
    /// Steps taken.
    pub steps: Vec<StepRecord>,
    /// The episode is over (solved, or out of steps).
    pub done: bool,
    /// Latent changes in the order of their steps (empty: the header's z throughout).
    pub steers: Vec<Steer>,
}

impl Record {
    /// The steer in force at observation `t`, if any.
    pub fn steer_at(&self, t: usize) -> Option<&Steer> {
        self.steers.iter().rev().find(|s| s.from <= t)
    }

    /// What the policy was acting on at observation `t`, in words.
    pub fn instruction_at(&self, t: usize) -> &str {
        self.steer_at(t)
            .map_or(self.header.instruction.as_str(), |s| s.said.as_str())
    }

    /// Adds a step taken elsewhere (a runner thread, a stream): the observation it led to,
    /// that observation's state, the step, and whether the episode is over.
    pub fn push(&mut self, frame: Frame, state: SimState, step: StepRecord, done: bool) {
        self.frames.push(frame);
        self.states.push(state);
        self.steps.push(step);
        self.done = done;
    }

    /// Drops everything after observation `t`: its frames, states and steps, and the steers
    /// that start later.
    pub fn truncate(&mut self, t: usize) {
        self.frames.truncate(t + 1);
        self.states.truncate(t + 1);
        self.steps.truncate(t);
        self.steers.retain(|s| s.from < t);
        self.done = false;
    }

    /// Distance to the goal at observation `t`.
    pub fn distance(&self, t: usize) -> f32 {
        match t {
            0 => self.header.start_distance,
            t => self.steps[t - 1].distance,
        }
    }

    /// Whether the last step solved the task.
    pub fn success(&self) -> bool {
        self.steps.last().is_some_and(|s| s.success)
    }

    /// Observation `t` drawn by `renderer`, with the goal region when `goal`.
    pub fn picture(&self, t: usize, renderer: &mut Renderer, goal: bool) -> Frame {
        let blocks = self.header.tabletop.block_set.blocks();
        let now = Scene::new(blocks, &self.states[t]);
        if goal {
            let start = Scene::new(blocks, &self.header.start);
            renderer.render_annotated(&now, &self.header.task.region(&now, &start))
        } else {
            renderer.render(&now)
        }
    }
}

enum Policy {
    Agent(Box<Agent>),
    Oracle(Oracle),
}

/// A rollout in progress.
pub struct Session {
    env: Tabletop,
    policy: Policy,
    record: Record,
    /// The environment at every observation, to go back to for a steer.
    saves: Vec<TabletopState>,
    /// The episode's seed (references and samples derive from it).
    seed: u64,
}

/// Default binning for the oracle when no checkpoint says otherwise.
const ORACLE_BINS: Bins = Bins {
    count: 21,
    range: 0.035,
};

impl Session {
    /// Resets the episode of `setup` and encodes its instruction. `agent` is needed unless
    /// the oracle acts; its image size decides the frame size.
    pub fn start(agent: Option<&Agent>, setup: &Setup) -> anyhow::Result<Self> {
        let size = agent.map_or(64, |a| a.config().image_size as u32);
        let tabletop = TabletopConfig {
            width: size,
            height: size,
            ..TabletopConfig::default()
        };
        let mut env = Tabletop::new(tabletop.clone())?;
        let seed = eval_seed(setup.seed, setup.family, 0);
        let first = env.reset(seed, TaskSpec::Family(setup.family))?;
        let (policy, instruction, z, bins, reference) = match (setup.oracle, agent) {
            (true, agent) => {
                let bins = agent.map_or(ORACLE_BINS, |a| Bins::of(a.config()));
                let oracle = Oracle::new(OracleConfig::default(), mix(seed));
                let said = format!("oracle, acting on the task itself: {}", env.instruction());
                (Policy::Oracle(oracle), said, None, bins, None)
            }
            (false, None) => anyhow::bail!("the agent needs a checkpoint (or use the oracle)"),
            (false, Some(agent)) => {
                let (said, latent, reference) = encode(agent, &env, &setup.instruction, seed)?;
                let bins = Bins::of(agent.config());
                let mut agent = Box::new(agent.clone());
                agent.reset(&latent.mu)?;
                let z = Some((latent.mu, latent.log_var));
                (Policy::Agent(agent), said, z, bins, reference)
            }
        };
        let header = Header {
            seed: setup.seed,
            family: setup.family,
            task: env.task().clone(),
            task_sentence: env.instruction().to_string(),
            instruction,
            policy: if setup.oracle { "oracle" } else { "agent" }.into(),
            z,
            tabletop,
            start: env.save().start,
            start_distance: env.distance_to_goal(),
            bins,
            reference,
        };
        let record = Record {
            header,
            states: vec![env.save().sim],
            frames: vec![first],
            steps: Vec::new(),
            done: false,
            steers: Vec::new(),
        };
        Ok(Self {
            saves: vec![env.save()],
            env,
            policy,
            record,
            seed,
        })
    }

    /// Goes back to observation `at` (dropping the steps after it) and acts from there on
    /// z blended from the episode's instruction towards `blend.towards`. The agent's memory
    /// is rebuilt by reading observations `0..at` again under the new z.
    pub fn steer(&mut self, at: usize, blend: &Blend) -> anyhow::Result<&Steer> {
        let Policy::Agent(agent) = &mut self.policy else {
            anyhow::bail!("the oracle acts on the task, not on a latent: steer the agent")
        };
        anyhow::ensure!(
            at < self.record.frames.len(),
            "observation {at} is not reached yet ({} so far)",
            self.record.frames.len()
        );
        anyhow::ensure!(
            (0.0..=1.0).contains(&blend.alpha),
            "the blend {} is outside 0..=1",
            blend.alpha
        );
        let (towards, b, _) = encode(agent, &self.env, &blend.towards, self.seed)?;
        let (mu, log_var) = self.record.header.z.clone().expect("an agent acts on z");
        let a = Latent { mu, log_var };
        let z = match blend.sample {
            None => mean_blend(&a, &b, blend.alpha),
            Some(seed) => mixture_sample(&a, &b, blend.alpha, seed),
        };
        let kind = if blend.sample.is_some() {
            "a sample of "
        } else {
            ""
        };
        let said = format!(
            "{kind}{:.0}% {} + {:.0}% {towards}",
            100.0 * (1.0 - blend.alpha),
            self.record.header.instruction,
            100.0 * blend.alpha
        );
        agent.reset(&z)?;
        for frame in &self.record.frames[..at] {
            agent.step(frame)?;
        }
        self.env.restore(&self.saves[at]);
        self.saves.truncate(at + 1);
        self.record.truncate(at);
        self.record.steers.push(Steer { from: at, said, z });
        Ok(self.record.steers.last().expect("just pushed"))
    }

    /// The rollout so far.
    pub fn record(&self) -> &Record {
        &self.record
    }

    /// Takes one action; does nothing once the episode is over. Returns the new step.
    pub fn step(&mut self) -> anyhow::Result<Option<&StepRecord>> {
        if self.record.done {
            return Ok(None);
        }
        let bins = self.record.header.bins;
        let (action, probs) = match &mut self.policy {
            Policy::Agent(agent) => {
                let observation = self.record.frames.last().expect("one frame per step + 1");
                let d = agent.step(observation)?;
                (d.mode(), d.probs)
            }
            Policy::Oracle(oracle) => {
                let action = oracle.act(&self.env);
                (action, action.map(|a| one_hot(bins, a)).to_vec())
            }
        };
        let transition = self.env.step(&action);
        self.saves.push(self.env.save());
        self.record.frames.push(transition.observation);
        self.record.states.push(self.env.save().sim);
        self.record.done = transition.outcome.done;
        self.record.steps.push(StepRecord {
            action,
            probs,
            success: transition.outcome.success,
            distance: self.env.distance_to_goal(),
        });
        Ok(self.record.steps.last())
    }

    /// Steps until the episode ends; `keep_going` is asked before each step.
    pub fn run(&mut self, mut keep_going: impl FnMut(&Record) -> bool) -> anyhow::Result<()> {
        while !self.record.done && keep_going(&self.record) {
            self.step()?;
        }
        Ok(())
    }
}

/// The instruction in words, its latent, and the reference video when it is one.
fn encode(
    agent: &Agent,
    env: &Tabletop,
    instruction: &Instruction,
    seed: u64,
) -> anyhow::Result<(String, Latent, Option<Reference>)> {
    Ok(match instruction {
        Instruction::TaskSentence => {
            let text = env.instruction();
            (format!("text: {text}"), agent.encode_text(text)?, None)
        }
        Instruction::Text(text) => (format!("text: {text}"), agent.encode_text(text)?, None),
        Instruction::Video(video) => {
            let latent = agent
                .encode_video(&video.frames)
                .with_context(|| format!("encoding {}", video.name))?;
            let said = format!("video: {} ({} frames)", video.name, video.frames.len());
            let reference = Reference {
                frames: video.frames.clone(),
                staged: video.staging.clone(),
            };
            (said, latent, Some(reference))
        }
        Instruction::Demonstration => {
            let mut stage = Tabletop::new(env.config().clone())?;
            let demo =
                reference_demonstration(&mut stage, TaskSpec::Exact(env.task().clone()), seed)?;
            let said = format!("video: oracle demonstration ({} frames)", demo.frames.len());
            let latent = agent.encode_video(&demo.frames)?;
            let reference = Reference {
                frames: demo.frames,
                staged: Some(Staging {
                    task: demo.task,
                    start: demo.states[0].clone(),
                    states: demo.states,
                }),
            };
            (said, latent, Some(reference))
        }
    })
}

/// (1 - alpha) mu_a + alpha mu_b.
pub fn mean_blend(a: &Latent, b: &Latent, alpha: f32) -> Vec<f32> {
    a.mu.iter()
        .zip(&b.mu)
        .map(|(x, y)| (1.0 - alpha) * x + alpha * y)
        .collect()
}

/// One draw from the mixture (1 - alpha) N(a) + alpha N(b): the component by its weight,
/// then z = mu + sigma * eps.
pub fn mixture_sample(a: &Latent, b: &Latent, alpha: f32, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let pick = if rng.random::<f32>() < alpha { b } else { a };
    pick.mu
        .iter()
        .zip(&pick.log_var)
        .map(|(m, lv)| m + (0.5 * lv).exp() * groot_core::seed::normal(&mut rng))
        .collect()
}

fn one_hot(bins: Bins, value: f32) -> Vec<f32> {
    let mut p = vec![0.0; bins.count];
    p[bins.index(value)] = 1.0;
    p
}
