//! Work off the UI thread: a job runs on its own thread, reports progress, can be
//! cancelled, and hands back its result once; the window keeps drawing meanwhile.

use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use std::sync::{Arc, Mutex};

/// How far a job has got.
#[derive(Clone, Debug, Default)]
pub struct Progress {
    /// What it is doing now ("embedding", "t-SNE").
    pub stage: String,
    /// Items done in this stage.
    pub done: usize,
    /// Items in this stage (0 when unknown).
    pub total: usize,
}

/// The unwind payload that stops a cancelled job from inside a callback it cannot return
/// an error from (t-SNE's epoch callback).
struct Cancelled;

/// What a job's body sees: progress to report and a cancel flag to honour.
#[derive(Clone)]
pub struct Worker {
    cancel: Arc<AtomicBool>,
    progress: Arc<Mutex<Progress>>,
    repaint: Option<egui::Context>,
}

impl Worker {
    /// Starts a stage of `total` items.
    pub fn stage(&self, stage: &str, total: usize) {
        *self.lock() = Progress {
            stage: stage.into(),
            done: 0,
            total,
        };
        self.repaint();
    }

    /// One more item of the stage is done.
    pub fn tick(&self) {
        self.lock().done += 1;
        self.repaint();
    }

    /// Sets the items done of the stage.
    pub fn set_done(&self, done: usize) {
        self.lock().done = done;
        self.repaint();
    }

    /// An error once the job has been cancelled (return it with `?`).
    pub fn check(&self) -> anyhow::Result<()> {
        anyhow::ensure!(!self.is_cancelled(), "cancelled");
        Ok(())
    }

    /// Whether the job has been cancelled.
    pub fn is_cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// Stops the job here if it has been cancelled, from any depth of calls.
    pub fn abort_if_cancelled(&self) {
        if self.is_cancelled() {
            std::panic::resume_unwind(Box::new(Cancelled));
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Progress> {
        self.progress.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn repaint(&self) {
        if let Some(ctx) = &self.repaint {
            ctx.request_repaint();
        }
    }
}

/// A running job with result type `T`.
pub struct Job<T> {
    /// What it is, for people ("loading assets/demo/run").
    pub name: String,
    worker: Worker,
    result: Receiver<anyhow::Result<T>>,
}

impl<T: Send + 'static> Job<T> {
    /// Runs `body` on a new thread; `repaint` (if any) is woken on progress and at the end.
    pub fn spawn(
        name: impl Into<String>,
        repaint: Option<egui::Context>,
        body: impl FnOnce(&Worker) -> anyhow::Result<T> + Send + 'static,
    ) -> Self {
        let worker = Worker {
            cancel: Arc::new(AtomicBool::new(false)),
            progress: Arc::new(Mutex::new(Progress::default())),
            repaint,
        };
        let (send, result) = channel();
        let inside = worker.clone();
        std::thread::spawn(move || {
            let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| body(&inside)));
            let result = match outcome {
                Ok(result) => result,
                Err(payload) if payload.is::<Cancelled>() => Err(anyhow::anyhow!("cancelled")),
                Err(payload) => Err(anyhow::anyhow!("the job crashed: {}", panic_text(&payload))),
            };
            let _ = send.send(result);
            inside.repaint();
        });
        Self {
            name: name.into(),
            worker,
            result,
        }
    }

    /// The result, once, when the job has finished.
    pub fn poll(&mut self) -> Option<anyhow::Result<T>> {
        match self.result.try_recv() {
            Ok(result) => Some(result),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => Some(Err(anyhow::anyhow!("the job vanished"))),
        }
    }

    /// Blocks until the job ends (headless rendering and tests).
    pub fn wait(self) -> anyhow::Result<T> {
        self.result
            .recv()
            .unwrap_or_else(|_| Err(anyhow::anyhow!("the job vanished")))
    }

    /// Asks the job to stop; its result will be an error saying so.
    pub fn cancel(&self) {
        self.worker.cancel.store(true, Ordering::Relaxed);
    }

    /// Whether [`Job::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.worker.is_cancelled()
    }

    /// Its progress now.
    pub fn progress(&self) -> Progress {
        self.worker.lock().clone()
    }
}

/// Removes the jobs that have ended from `jobs` and returns their names and results; a
/// cancelled job is dropped whatever it came back with.
pub fn finished<T: Send + 'static>(jobs: &mut Vec<Job<T>>) -> Vec<(String, anyhow::Result<T>)> {
    let mut done = Vec::new();
    jobs.retain_mut(|job| match job.poll() {
        Some(_) if job.is_cancelled() => false,
        Some(result) => {
            done.push((job.name.clone(), result));
            false
        }
        None => true,
    });
    done
}

fn panic_text(payload: &Box<dyn std::any::Any + Send>) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// Draws a job's progress bar and a cancel button; true when cancel was clicked.
pub fn progress_ui<T: Send + 'static>(ui: &mut egui::Ui, job: &Job<T>) -> bool {
    let p = job.progress();
    let fraction = if p.total > 0 {
        p.done as f32 / p.total as f32
    } else {
        0.0
    };
    let mut cancel = false;
    ui.horizontal(|ui| {
        ui.spinner();
        let text = if p.total > 0 {
            format!("{}: {} {}/{}", job.name, p.stage, p.done, p.total)
        } else {
            format!("{}: {}", job.name, p.stage)
        };
        ui.add(
            egui::ProgressBar::new(fraction)
                .text(text)
                .desired_width(320.0),
        );
        if ui.button("Cancel").clicked() {
            job.cancel();
            cancel = true;
        }
    });
    cancel
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spin_until_cancelled(w: &Worker) -> anyhow::Result<usize> {
        w.stage("spinning", 0);
        loop {
            w.check()?;
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }

    #[test]
    fn a_cancelled_job_ends_with_an_error_saying_so() {
        let job = Job::spawn("spin", None, spin_until_cancelled);
        std::thread::sleep(std::time::Duration::from_millis(20));
        assert_eq!(job.progress().stage, "spinning");
        job.cancel();
        assert_eq!(job.wait().unwrap_err().to_string(), "cancelled");
    }

    #[test]
    fn a_job_cancelled_inside_a_callback_unwinds_to_cancelled() {
        let job = Job::spawn("deep", None, |w| {
            (0..).for_each(|_| {
                w.abort_if_cancelled();
                std::thread::sleep(std::time::Duration::from_millis(1));
            });
            Ok(())
        });
        job.cancel();
        assert_eq!(job.wait().unwrap_err().to_string(), "cancelled");
    }

    #[test]
    fn a_panicking_job_is_an_error_not_a_crash() {
        let job: Job<()> = Job::spawn("bad", None, |_| panic!("index out of range"));
        let err = job.wait().unwrap_err().to_string();
        assert!(err.contains("index out of range"), "{err}");
    }

    #[test]
    fn a_finished_job_hands_back_its_result_once() {
        let mut job = Job::spawn("sum", None, |w| {
            w.stage("adding", 3);
            (0..3).for_each(|_| w.tick());
            Ok(6)
        });
        let result = loop {
            if let Some(r) = job.poll() {
                break r;
            }
        };
        assert_eq!(result.unwrap(), 6);
        assert_eq!(job.progress().done, 3);
    }
}
