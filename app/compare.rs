//! Two checkpoints on one episode, side by side: the same layout, the same instruction
//! (the same reference video, for a video), stepped together, so that where their
//! behaviour parts is a step a person can go to. The inspector's A/B rollout and `groot
//! rollout --ckpt A --ckpt B` both drive this.

use groot_core::model::Agent;

use crate::session::{Record, Session, Setup};

/// Two rollouts of one setup.
pub struct Pair {
    /// The first checkpoint's rollout.
    pub a: Session,
    /// The second's.
    pub b: Session,
}

impl Pair {
    /// Starts both agents on `setup`'s episode; they must read frames of one size, so that
    /// they see the same pixels.
    pub fn start(a: &Agent, b: &Agent, setup: &Setup) -> anyhow::Result<Self> {
        let (sa, sb) = (a.config().image_size, b.config().image_size);
        anyhow::ensure!(
            sa == sb,
            "the two checkpoints read {sa}x{sa} and {sb}x{sb} frames: an A/B rollout needs one size"
        );
        anyhow::ensure!(
            !setup.oracle,
            "an A/B rollout compares two agents, not the oracle"
        );
        Ok(Self {
            a: Session::start(Some(a), setup)?,
            b: Session::start(Some(b), setup)?,
        })
    }

    /// One step of each rollout that is not over; false once both are.
    pub fn step(&mut self) -> anyhow::Result<bool> {
        let a = self.a.step()?.is_some();
        let b = self.b.step()?.is_some();
        Ok(a || b)
    }

    /// Steps both until they end.
    pub fn run(&mut self) -> anyhow::Result<()> {
        while self.step()? {}
        Ok(())
    }

    /// See [`first_divergence`].
    pub fn divergence(&self) -> Option<usize> {
        first_divergence(self.a.record(), self.b.record())
    }
}

/// The first step at which the two rollouts' actions differ by more than one bin on some
/// axis (by more than one and a half bin widths, so that two bin centres one apart do not
/// count), or at which one rollout has ended and the other acts; None while they agree.
/// Before it the two acted alike within a bin, from one layout, so it is where their
/// policies part rather than where small differences have carried them apart.
pub fn first_divergence(a: &Record, b: &Record) -> Option<usize> {
    let width = |r: &Record| 2.0 * r.header.bins.range / (r.header.bins.count - 1) as f32;
    let tolerance = 1.5 * width(a).max(width(b));
    let parted = a.steps.iter().zip(&b.steps).position(|(x, y)| {
        x.action
            .iter()
            .zip(&y.action)
            .any(|(p, q)| (p - q).abs() > tolerance)
    });
    let ended = (a.steps.len() != b.steps.len() && (a.done || b.done))
        .then(|| a.steps.len().min(b.steps.len()));
    parted.or(ended)
}
