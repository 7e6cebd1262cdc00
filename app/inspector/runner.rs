//! The rollout's own thread: it starts the episode (encoding the instruction may take a
//! while) and then steps only as far as the panel asks, sending each step back, so the
//! window never waits for the model.

use std::sync::mpsc::{Receiver, Sender, channel};

use groot_core::env::Frame;
use groot_core::env::tabletop::physics::SimState;
use groot_core::model::Agent;

use crate::session::{Record, Session, Setup, StepRecord};

/// What the runner reports.
pub enum Event {
    /// The episode is reset and instructed.
    Started(Box<Record>),
    /// One more step: the new observation and its state, the step, and whether the episode is over.
    Step(Frame, SimState, StepRecord, bool),
    /// Starting or stepping failed.
    Failed(String),
}

/// The episode's thread: told how many steps to have taken, it steps until it has.
pub struct Runner {
    /// Steps wanted (the runner takes the largest it has been sent).
    pub target: Sender<usize>,
    /// What it did.
    pub events: Receiver<Event>,
}

impl Runner {
    /// Starts `setup` on a new thread; `repaint` is woken at every event.
    pub fn spawn(agent: Option<Agent>, setup: Setup, repaint: Option<egui::Context>) -> Self {
        let (target, targets) = channel::<usize>();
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
            while let Ok(first) = targets.recv() {
                let goal = targets.try_iter().fold(first, usize::max);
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
