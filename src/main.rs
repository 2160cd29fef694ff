//! `puzzle`: parse, start logging, run, exit with the command's code.

use clap::Parser;
use puzzleswarm::cli::Cli;
use puzzleswarm::commands::run_cli;

fn main() {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            // Usage errors are bad input (2); --help and --version are not errors.
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            std::process::exit(code);
        }
    };
    // Diagnostics go to stderr, filtered by PUZZLE_LOG (default: warnings, and what the process
    // loops and the transports report; PUZZLE_LOG=debug shows collisions). iceoryx2 logs on
    // its own, errors only unless IOX2_LOG_LEVEL says otherwise.
    puzzle_process::init_logging("warn,puzzleswarm=info,puzzle_transport=info");
    // Unlocked handles, locked per write: a lock held for the whole command would block every
    // other thread that logs (zenoh's runtime threads do), and a session close that waits on
    // such a thread would then never return.
    let code = run_cli(cli, &mut std::io::stdout(), &mut std::io::stderr());
    std::process::exit(code);
}
