//! The rollout's own thread: it starts the episode (encoding the instruction may take a
//! while) and then steps only as far as the panel asks, sending each step back, so the
//! window never waits for the model.

use std::sync::mpsc::{Receiver, Sender, channel};

use groot_core::env::Frame;
use groot_core::env::tabletop::physics::SimState;
use groot_core::model::Agent;

use crate::session::{Blend, Record, Session, Setup, Steer, StepRecord};

/// What the runner reports.
pub enum Event {
    /// The episode is reset and instructed.
    Started(Box<Record>),
    /// One more step: the new observation and its state, the step, and whether the episode is over.
    Step(Frame, SimState, StepRecord, bool),
    /// The episode went back to `Steer::from` and acts on the steer's z from there.
    Steered(Steer),
    /// Starting or stepping failed.
    Failed(String),
    /// A steer failed; the episode goes on as it was.
    SteerFailed(String),
}

/// What the panel asks of the runner.
pub enum Command {
    /// Have taken this many steps (the runner keeps the largest it has been sent).
    StepTo(usize),
    /// Go back to this observation and act on a blended latent from there.
    Steer(usize, Blend),
}

/// The episode's thread: told how many steps to have taken, it steps until it has.
pub struct Runner {
    /// What the panel asks, in order.
    pub target: Sender<Command>,
    /// What it did.
    pub events: Receiver<Event>,
}

impl Runner {
    /// Starts `setup` on a new thread; `repaint` is woken at every event.
    pub fn spawn(agent: Option<Agent>, setup: Setup, repaint: Option<egui::Context>) -> Self {
        let (target, commands) = channel::<Command>();
        let (send, events) = channel();
        std::thread::spawn(move || {
            let wake = || {
                if let Some(ctx) = &repaint {
                    ctx.request_repaint();
                }
            };
            let mut session = match Session::start(agent.as_ref(), &setup) {
                Ok(s) => s,
                Err(e) => {
                    let _ = send.send(Event::Failed(format!("{e:#}")));
                    return wake();
                }
            };
            if send
                .send(Event::Started(Box::new(session.record().clone())))
                .is_err()
            {
                return;
            }
            wake();
            let mut goal = 0;
            while let Ok(first) = commands.recv() {
                for command in std::iter::once(first).chain(commands.try_iter()) {
                    let event = match command {
                        Command::StepTo(steps) => {
                            goal = goal.max(steps);
                            continue;
                        }
                        Command::Steer(at, blend) => match session.steer(at, &blend) {
                            Ok(steer) => Event::Steered(steer.clone()),
                            Err(e) => Event::SteerFailed(format!("steer: {e:#}")),
                        },
                    };
                    if send.send(event).is_err() {
                        return;
                    }
                    wake();
                }
                while session.record().steps.len() < goal && !session.record().done {
                    let step = match session.step() {
                        Ok(Some(step)) => step.clone(),
                        Ok(None) => break,
                        Err(e) => {
                            let _ = send.send(Event::Failed(format!("{e:#}")));
                            return wake();
                        }
                    };
                    let r = session.record();
                    let frame = r.frames.last().expect("a frame per step").clone();
                    let state = r.states.last().expect("a state per step").clone();
                    if send.send(Event::Step(frame, state, step, r.done)).is_err() {
                        return;
                    }
                    wake();
                }
            }
        });
        Self { target, events }
    }
}
