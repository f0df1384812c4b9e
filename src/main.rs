//! `pegrl`: thin entry point. Parse, run, print any error on one line, exit 2 (3 when a
//! training diverged, 128 + the signal when a signal stopped it).

use std::process::ExitCode;

use clap::Parser;

mod cli;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("pegrl: {err:#}");
            let code = err
                .downcast_ref::<pegrl::Error>()
                .map_or(2, pegrl::Error::exit_code);
            ExitCode::from(code)
        }
    }
}
