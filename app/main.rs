//! The `groot` binary: parses the command line and reports errors in one line.

use clap::Parser;
use clap::error::ErrorKind;

// glibc's malloc hands tensor-sized blocks back to the kernel and page-faults them in again
// at every training step; mimalloc with purging off keeps them. Measured with
// `groot train --config cpu` on 2 cores: 15.1 segments/s (glibc), 16.3 (mimalloc),
// 21.4 (mimalloc, no purging).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// mimalloc's `mi_option_purge_delay` (v2 and v3 headers).
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

fn main() {
    // SAFETY: sets a process-wide allocator option; -1 means freed memory is never purged.
    unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) };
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
