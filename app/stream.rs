//! A rollout streamed to a running Rerun viewer as it is computed, over Rerun's gRPC (what
//! `rerun` listens on: 127.0.0.1:9876 unless told otherwise), with the entities of the .rrd
//! export ([`crate::rrd`]). Logging happens on a thread of its own, fed by an unbounded
//! channel: a slow or vanished viewer can hold that thread up, never the window or the
//! episode.

use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::sync::mpsc::{Sender, channel};
use std::time::Duration;

use anyhow::Context;
use groot_core::env::Frame;
use groot_core::env::tabletop::physics::SimState;

use crate::rrd;
use crate::session::{Record, Steer, StepRecord};

/// Where `rerun` listens by default.
pub const DEFAULT_ADDR: &str = "127.0.0.1:9876";
/// How long to wait for a viewer to accept the connection.
const CONNECT_TIMEOUT: Duration = Duration::from_millis(500);
/// How long the stream waits for the viewer to take what is left when it ends.
const FLUSH_TIMEOUT: Duration = Duration::from_secs(2);

/// What the stream is told as the episode goes on.
pub enum Update {
    /// The episode as it is so far (at its start, or when streaming is switched on).
    Record(Box<Record>),
    /// One more step: the new observation, its state, the step, and whether the episode is over.
    Step(Frame, SimState, StepRecord, bool),
    /// The episode went back to the steer's step and acts on its z from there.
    Steered(Steer),
}

/// A connection to a viewer.
pub struct Stream {
    /// The viewer's address.
    pub addr: SocketAddr,
    updates: Sender<Update>,
    logger: std::thread::JoinHandle<()>,
}

impl Stream {
    /// Connects to the viewer at `addr` (host:port), failing at once when nothing listens
    /// there.
    pub fn connect(addr: &str) -> anyhow::Result<Self> {
        let socket = addr
            .to_socket_addrs()
            .ok()
            .and_then(|mut a| a.next())
            .with_context(|| format!("{addr}: not a host:port address"))?;
        TcpStream::connect_timeout(&socket, CONNECT_TIMEOUT).with_context(|| {
            format!("no Rerun viewer at {addr} (start one with `rerun`, or give another address)")
        })?;
        let rec = rerun::RecordingStreamBuilder::new(rrd::APPLICATION)
            .connect_grpc_opts(format!("rerun+http://{socket}/proxy"))
            .with_context(|| format!("{addr}: cannot stream to it"))?;
        let (updates, received) = channel::<Update>();
        let logger = std::thread::spawn(move || {
            let mut record: Option<Record> = None;
            for update in received {
                if let Err(e) = apply(&rec, &mut record, update) {
                    eprintln!("streaming to Rerun stopped: {e:#}");
                    break;
                }
            }
            let _ = rec.flush_with_timeout(FLUSH_TIMEOUT);
        });
        Ok(Self {
            addr: socket,
            updates,
            logger,
        })
    }

    /// Waits until everything queued has gone to the viewer (or the flush timed out).
    pub fn finish(self) {
        drop(self.updates);
        let _ = self.logger.join();
    }

    /// Queues `update` for the viewer; never blocks.
    pub fn send(&self, update: Update) {
        let _ = self.updates.send(update);
    }
}

/// Logs what `update` adds to the episode, keeping the stream's own copy of it.
fn apply(
    rec: &rerun::RecordingStream,
    record: &mut Option<Record>,
    update: Update,
) -> anyhow::Result<()> {
    match update {
        Update::Record(r) => {
            rec.reset_time();
            rrd::log_header(rec, "", &r)?;
            for t in 0..r.frames.len() {
                rrd::log_observation(rec, "", &r, t)?;
            }
            *record = Some(*r);
        }
        Update::Step(frame, state, step, done) => {
            let Some(r) = record else { return Ok(()) };
            let t = r.steps.len();
            r.push(frame, state, step, done);
            rrd::log_step(rec, "", r, t)?;
            rrd::log_frame(rec, "", r, t + 1)?;
        }
        Update::Steered(steer) => {
            let Some(r) = record else { return Ok(()) };
            r.truncate(steer.from);
            r.steers.push(steer);
            rrd::log_frame(rec, "", r, r.frames.len() - 1)?;
        }
    }
    Ok(())
}
