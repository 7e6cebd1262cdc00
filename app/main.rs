//! The `groot` binary: parses the command line and reports errors in one line.

use clap::Parser;

fn main() {
    let cli = groot::cli::Cli::parse();
    if let Err(err) = groot::cli::run(cli) {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}
