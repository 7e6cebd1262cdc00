//! Simulated benchmarks behind one [`Environment`] trait.

pub mod atari;
pub mod frame;
pub mod tabletop;

pub use frame::Frame;

/// What one step did, apart from the new observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    /// Reward for this step (the tabletop pays 1 on every step that ends in success).
    pub reward: f32,
    /// The episode is over: it succeeded or ran out of steps.
    pub done: bool,
    /// The task's success test holds after this step.
    pub success: bool,
}

/// What one call to [`Environment::step`] returns.
#[derive(Clone, Debug)]
pub struct Transition {
    /// The observation after the action.
    pub observation: Frame,
    /// Reward, end of episode and success.
    pub outcome: Outcome,
}

/// A benchmark: seeded resets, steps, top-down frames and exact state snapshots.
pub trait Environment {
    /// One control command.
    type Action;
    /// What the episode is asked to do (a family to sample from, or an exact task).
    type Task;
    /// A complete snapshot: restoring it and stepping reproduces the original run bit for bit.
    type State: Clone;

    /// Starts an episode; the same seed and task give the same layout, bit for bit.
    fn reset(&mut self, seed: u64, task: Self::Task) -> anyhow::Result<Frame>;
    /// Applies one action and renders the result.
    fn step(&mut self, action: &Self::Action) -> Transition;
    /// The current observation.
    fn render(&mut self) -> Frame;
    /// Snapshot of everything the next steps depend on.
    fn save(&self) -> Self::State;
    /// Returns to a snapshot taken by [`Environment::save`].
    fn restore(&mut self, state: &Self::State);
}
