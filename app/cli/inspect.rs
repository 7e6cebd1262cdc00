//! `groot inspect` (and `groot` alone): the inspector window.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;

use crate::inspector::{Inspector, demo_paths};
use crate::video;

#[derive(Args, Debug, Default)]
pub struct InspectArgs {
    /// Run directory (from `groot train`) to open.
    #[arg(long)]
    ckpt: Option<PathBuf>,
    /// Dataset directory to open.
    #[arg(long)]
    data: Option<PathBuf>,
    /// More to open: runs (compared in the spectrum), datasets, reference videos.
    paths: Vec<PathBuf>,
    /// Print the time to the first frame, then frame times every two seconds, to stderr.
    #[arg(long)]
    timings: bool,
}

pub fn run(args: InspectArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let mut paths: Vec<PathBuf> = args
        .ckpt
        .iter()
        .chain(&args.data)
        .chain(&args.paths)
        .cloned()
        .collect();
    if paths.is_empty() {
        paths = demo_paths();
    }
    for path in &paths {
        video::classify(path)?;
    }
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("groot inspector")
            .with_inner_size([1440.0, 900.0])
            .with_drag_and_drop(true),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    let timings = args.timings;
    eframe::run_native(
        "groot inspector",
        options,
        Box::new(move |cc| {
            crate::inspector::install_fonts(&cc.egui_ctx);
            let inspector = Inspector::new(&paths, Some(cc.egui_ctx.clone()));
            Ok(Box::new(Timed::new(inspector, started, timings)))
        }),
    )
    .map_err(|e| anyhow::anyhow!("the window could not open: {e}"))
}

/// The inspector with optional frame timing.
struct Timed {
    inspector: Inspector,
    started: Instant,
    enabled: bool,
    first: bool,
    window: Instant,
    frames: Vec<f64>,
}

impl Timed {
    fn new(inspector: Inspector, started: Instant, enabled: bool) -> Self {
        Self {
            inspector,
            started,
            enabled,
            first: true,
            window: Instant::now(),
            frames: Vec::new(),
        }
    }

    fn report(&mut self, frame_ms: f64) {
        if self.first {
            self.first = false;
            eprintln!(
                "first frame {:.0} ms after start",
                self.started.elapsed().as_secs_f64() * 1e3
            );
            return;
        }
        self.frames.push(frame_ms);
        if self.window.elapsed().as_secs_f64() >= 2.0 {
            let n = self.frames.len() as f64;
            let mean = self.frames.iter().sum::<f64>() / n;
            let mut sorted = self.frames.clone();
            sorted.sort_by(f64::total_cmp);
            let p95 = sorted[((n * 0.95) as usize).min(sorted.len() - 1)];
            eprintln!(
                "{:.0} frames/s; ui pass mean {mean:.2} ms, p95 {p95:.2} ms, max {:.2} ms",
                n / self.window.elapsed().as_secs_f64(),
                sorted[sorted.len() - 1]
            );
            self.frames.clear();
            self.window = Instant::now();
        }
    }
}

impl eframe::App for Timed {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let start = Instant::now();
        self.inspector.show(ui);
        if self.enabled {
            self.report(start.elapsed().as_secs_f64() * 1e3);
        }
    }
}
