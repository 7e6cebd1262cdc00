//! `groot export`: a run's latest checkpoint as a small, shareable run directory.

use std::path::PathBuf;

use clap::Args;
use groot_core::run::{Run, export};

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// Run directory (from `groot train`).
    run: PathBuf,
    /// The new run directory (replaced if it exists).
    #[arg(long)]
    out: PathBuf,
    /// Store the weights as f16 (half the size; loads back as f32).
    #[arg(long)]
    half: bool,
}

pub fn run(args: ExportArgs) -> anyhow::Result<()> {
    let run = Run::open(&args.run)?;
    let state = export(&run, &args.out, args.half)?;
    println!(
        "exported step {} of {} to {} (no optimiser state)",
        state.step,
        args.run.display(),
        args.out.display()
    );
    Ok(())
}
