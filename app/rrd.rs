//! Rollouts as Rerun recordings (.rrd): every observation, action, action distribution and
//! success on a `step` timeline; the instruction, the task and z once, as static data. An
//! A/B recording holds one entity tree per checkpoint (`a/observation`, `b/observation`,
//! ...) on the same timeline. Open one with `rerun out.rrd` (`pip install rerun-sdk==0.36.3`).

use anyhow::Context;
use std::path::Path;

use crate::session::Record;

/// Application id the recordings carry.
pub const APPLICATION: &str = "groot";
/// The timeline every per-step entity is logged on.
pub const TIMELINE: &str = "step";

/// Writes `record` to `path` through a temporary name.
pub fn write(record: &Record, path: &Path) -> anyhow::Result<()> {
    write_trees(&[("", record)], None, path)
}

/// Writes each record under its own root entity (`""`: at the top), and the step at which
/// they part, when there is one, as the static text `divergence`.
pub fn write_trees(
    trees: &[(&str, &Record)],
    divergence: Option<usize>,
    path: &Path,
) -> anyhow::Result<()> {
    let partial = path.with_extension("rrd.partial");
    let written = (|| {
        let rec = rerun::RecordingStreamBuilder::new(APPLICATION)
            .save(&partial)
            .with_context(|| format!("{}: cannot create", partial.display()))?;
        let logged = (|| {
            for (root, record) in trees {
                log(&rec, root, record)?;
            }
            if trees.len() > 1 {
                let said = match divergence {
                    Some(t) => format!("the actions first differ by more than a bin at step {t}"),
                    None => "the actions never differ by more than a bin".into(),
                };
                rec.log_static("divergence", &rerun::TextDocument::new(said))?;
            }
            anyhow::Ok(())
        })();
        logged.with_context(|| format!("{}: cannot write", partial.display()))?;
        rec.flush_blocking()
            .with_context(|| format!("{}: cannot write", partial.display()))
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    written?;
    groot_core::atomic::commit_file(&partial, path)
}

fn log(rec: &rerun::RecordingStream, root: &str, record: &Record) -> anyhow::Result<()> {
    log_header(rec, root, record)?;
    for t in 0..record.frames.len() {
        log_observation(rec, root, record, t)?;
    }
    Ok(())
}

/// `name` under `root` (`""`: at the top).
fn at(root: &str, name: &str) -> String {
    if root.is_empty() {
        name.to_string()
    } else {
        format!("{root}/{name}")
    }
}

/// What stays fixed through the rollout, as static data.
pub fn log_header(rec: &rerun::RecordingStream, root: &str, record: &Record) -> anyhow::Result<()> {
    let h = &record.header;
    let about = format!(
        "policy: {}\ninstruction: {}\ntask ({}): {}\nseed: {}",
        h.policy, h.instruction, h.family, h.task_sentence, h.seed
    );
    rec.log_static(at(root, "instruction"), &rerun::TextDocument::new(about))?;
    if let Some((mu, log_var)) = &h.z {
        rec.log_static(at(root, "z/mu"), &rerun::BarChart::new(mu.as_slice()))?;
        rec.log_static(
            at(root, "z/log_var"),
            &rerun::BarChart::new(log_var.as_slice()),
        )?;
    }
    Ok(())
}

/// Observation `t` on the step timeline: the frame and a steer that starts there, then the
/// step taken at it when there is one.
pub fn log_observation(
    rec: &rerun::RecordingStream,
    root: &str,
    record: &Record,
    t: usize,
) -> anyhow::Result<()> {
    log_frame(rec, root, record, t)?;
    log_step(rec, root, record, t)
}

/// Observation `t`'s frame, the reference video's frame beside it (when the agent was
/// shown one), and the steer that starts at it.
pub fn log_frame(
    rec: &rerun::RecordingStream,
    root: &str,
    record: &Record,
    t: usize,
) -> anyhow::Result<()> {
    rec.set_time_sequence(TIMELINE, t as i64);
    let frame = &record.frames[t];
    rec.log(
        at(root, "observation"),
        &rerun::Image::from_rgb24(frame.rgb.clone(), [frame.width, frame.height]),
    )?;
    if let Some(reference) = &record.header.reference {
        let frame = &reference.frames[reference.index_at(t)];
        rec.log(
            at(root, "reference"),
            &rerun::Image::from_rgb24(frame.rgb.clone(), [frame.width, frame.height]),
        )?;
    }
    if let Some(steer) = record.steers.iter().find(|s| s.from == t) {
        rec.log(at(root, "steer"), &rerun::TextLog::new(steer.said.as_str()))?;
        rec.log(
            at(root, "z/steered"),
            &rerun::BarChart::new(steer.z.as_slice()),
        )?;
    }
    Ok(())
}

/// The step taken at observation `t` (action, its distribution, success, distance), if
/// it has been taken.
pub fn log_step(
    rec: &rerun::RecordingStream,
    root: &str,
    record: &Record,
    t: usize,
) -> anyhow::Result<()> {
    let Some(step) = record.steps.get(t) else {
        return Ok(());
    };
    rec.set_time_sequence(TIMELINE, t as i64);
    for (axis, name) in ["x", "y"].iter().enumerate() {
        rec.log(
            at(root, &format!("action/{name}")),
            &rerun::Scalars::single(step.action[axis] as f64),
        )?;
        rec.log(
            at(root, &format!("action_probs/{name}")),
            &rerun::BarChart::new(step.probs[axis].as_slice()),
        )?;
    }
    rec.log(
        at(root, "success"),
        &rerun::Scalars::single(f64::from(u8::from(step.success))),
    )?;
    rec.log(
        at(root, "distance"),
        &rerun::Scalars::single(step.distance as f64),
    )?;
    Ok(())
}
