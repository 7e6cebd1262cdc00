//! The `groot` binary: parses the command line and reports errors in one line.

use clap::Parser;
use clap::error::ErrorKind;

fn main() {
    let cli = match groot::cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e)
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) =>
        {
            e.exit()
        }
        Err(e) => {
            // clap's own message, without the usage block under it.
            let rendered = e.render().to_string();
            let first = rendered.lines().next().unwrap_or("error: bad arguments");
            eprintln!("{first} (see --help)");
            std::process::exit(2);
        }
    };
    if let Err(err) = groot::cli::run(cli) {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}
