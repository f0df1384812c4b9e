//! `pegrl`: thin entry point. Parse, run, print any error on one line, exit 2.

use std::process::ExitCode;

use clap::Parser;

mod cli;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("pegrl: {err:#}");
            ExitCode::from(2)
        }
    }
}
