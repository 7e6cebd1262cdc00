//! The command line: one subcommand per job, each a thin layer over `groot-core`.

#[cfg(feature = "atari")]
mod atari;
mod bench;
mod bench_train;
mod data;
mod embed;
mod eval;
#[cfg(feature = "atari")]
mod eval_returns;
mod experiment;
mod experiment_report;
mod export;
mod generate;
mod inspect;
mod oracle;
mod plot;
mod return_table;
mod rollout;
#[cfg(feature = "atari")]
mod rollout_atari;
mod screenshot;
mod spectrum;
mod state_policy;
mod table;
mod train;

use clap::{Parser, Subcommand};

/// GROOT-2 in Rust: a tabletop benchmark, weakly labeled demonstrations, and the tools to
/// look at them.
#[derive(Parser, Debug)]
#[command(name = "groot", version, about)]
pub struct Cli {
    /// With no command, the inspector opens on the bundled demo.
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the scripted oracle on seeded episodes and print its success per family.
    Oracle(oracle::OracleArgs),
    /// Generate a dataset of oracle demonstrations.
    #[command(subcommand)]
    Gen(generate::GenCommand),
    /// Look inside a dataset.
    #[command(subcommand)]
    Data(data::DataCommand),
    /// Train GROOT-2 on a dataset (L_dem on unlabeled segments, L_lab on labeled ones).
    Train(train::TrainArgs),
    /// Roll a checkpoint out on fresh layouts and print its success per family.
    Eval(eval::EvalArgs),
    /// Draw a run's training curves (BC, KL, R, alignment NLL) to a PNG.
    Plot(plot::PlotArgs),
    /// Score dataset segments with a checkpoint: BC, KL and R = BC/(BC+KL).
    Spectrum(spectrum::SpectrumArgs),
    /// Run an experiment end to end: train its rows, evaluate them, write the report.
    #[command(subcommand)]
    Experiment(experiment::ExperimentCommand),
    /// Train and evaluate the state-input baseline: the true positions instead of pixels.
    StatePolicy(state_policy::StatePolicyArgs),
    /// Copy a run's latest checkpoint without optimiser state, optionally in f16.
    Export(export::ExportArgs),
    /// Embed dataset videos and their instructions; report retrieval; t-SNE them to JSON.
    Embed(embed::EmbedArgs),
    /// Roll out one episode without a window, to a Rerun recording and/or a GIF (an Atari run:
    /// one game told a return, to a GIF).
    Rollout(rollout::RolloutArgs),
    /// Open the inspector (latent explorer, spectrum, rollout, dataset browser).
    Inspect(inspect::InspectArgs),
    /// Measure the inspector: start-up, frame time while a rollout plays, t-SNE.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Render every inspector panel headlessly (offscreen wgpu) to PNG files.
    Screenshot(screenshot::ScreenshotArgs),
    /// Atari through ALE (the `atari` feature): fetch the ROMs, play graded demonstrators.
    #[cfg(feature = "atari")]
    #[command(subcommand)]
    Atari(atari::AtariCommand),
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    let Some(command) = cli.command else {
        return inspect::run(inspect::InspectArgs::default());
    };
    match command {
        Command::Oracle(args) => oracle::run(args),
        Command::Gen(command) => generate::run(command),
        Command::Data(command) => data::run(command),
        Command::Train(args) => train::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Plot(args) => plot::run(args),
        Command::Spectrum(args) => spectrum::run(args),
        Command::Experiment(command) => experiment::run(command),
        Command::StatePolicy(args) => state_policy::run(args),
        Command::Export(args) => export::run(args),
        Command::Embed(args) => embed::run(args),
        Command::Rollout(args) => rollout::run(args),
        Command::Inspect(args) => inspect::run(args),
        Command::Screenshot(args) => screenshot::run(args),
        Command::Bench(command) => bench::run(command),
        #[cfg(feature = "atari")]
        Command::Atari(command) => atari::run(command),
    }
}
