//! `pegrl`: thin entry point. Parse, run, print any error on one line, exit 2 (3 when a
//! training diverged, 128 + the signal when a signal stopped it).
#![warn(clippy::too_many_lines)]

use std::process::ExitCode;

use clap::Parser;

mod cli;

/// mimalloc as the global allocator: a SAC step allocates and frees hundreds of tensors of
/// 0.1–1 MB, which glibc's malloc serves with fresh pages (page faults) far more often
/// (measured side by side: 14.0–14.5 ms → 12.7–13.1 ms per gradient step).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    // A reader that stops early (`pegrl eval | head -3`) ends the process as it does other Unix
    // tools, by SIGPIPE, instead of a panic in `println!`. A training ended so resumes as after
    // any kill (tests/crash.rs kills runs at random moments).
    // SAFETY: at the start of main, before any thread exists; SIG_DFL is a valid disposition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let args = match cli::Cli::try_parse() {
        Ok(args) => args,
        Err(err) => return clap_exit(&err),
    };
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

/// `--help` and `--version` as clap prints them; a usage error as one line (clap's first,
/// which names the bad argument or value), exit 2.
fn clap_exit(err: &clap::Error) -> ExitCode {
    if !err.use_stderr() {
        let _ = err.print();
        return ExitCode::SUCCESS;
    }
    let text = err.render().to_string();
    let first = text.lines().next().unwrap_or("invalid arguments");
    let first = first.strip_prefix("error: ").unwrap_or(first);
    eprintln!("pegrl: {first} (see pegrl --help)");
    ExitCode::from(2)
}
