//! MuJoCo's messages, routed into pegrl instead of the terminal and `MUJOCO_LOG.TXT`.
//!
//! MuJoCo's own handler prints every warning (an unstable simulation raises one per physics
//! step: 14,500 lines were seen for one bad config) and appends it to `MUJOCO_LOG.TXT` in the
//! working directory. Here warnings are only counted and the first one kept: the episode that
//! raised it already ends as `unstable` (`physics.rs` reads MuJoCo's warning counters), and
//! the training loop writes them to its CSV log (`take_warnings`). An error, after which
//! MuJoCo cannot go on, is printed as one line and ends the process with exit code 2.
//! `physics.rs` installs the handler before the first model is compiled.

use std::sync::Mutex;
use std::sync::Once;
use std::sync::atomic::{AtomicU64, Ordering};

use mujoco_rs::prelude::{MjLogMessage, set_log_handler};
use mujoco_rs::wrappers::mj_logging::MjtLogLevel;

static WARNINGS: AtomicU64 = AtomicU64::new(0);
/// The first warning since the last [`take_warnings`].
static FIRST: Mutex<Option<String>> = Mutex::new(None);

/// Route MuJoCo's messages here (once per process; later calls do nothing).
pub fn install() {
    static INSTALLED: Once = Once::new();
    INSTALLED.call_once(|| {
        // SAFETY: runs before any model is loaded in this process (`Physics::new` calls it
        // first), and `Once` keeps a second thread from racing it.
        unsafe { set_log_handler(handler) };
    });
}

/// The subject line of a message; a text that is not UTF-8 must not panic across the FFI.
fn subject(message: &MjLogMessage) -> String {
    std::panic::catch_unwind(|| message.subject().to_string())
        .unwrap_or_else(|_| "(a message that is not UTF-8)".into())
}

fn handler(message: &MjLogMessage) {
    match message.level() {
        MjtLogLevel::mjLOG_WARNING => {
            WARNINGS.fetch_add(1, Ordering::Relaxed);
            if let Ok(mut first) = FIRST.lock()
                && first.is_none()
            {
                *first = Some(subject(message));
            }
        }
        MjtLogLevel::mjLOG_ERROR => {
            eprintln!("pegrl: MuJoCo error: {}", subject(message));
            std::process::exit(2);
        }
        _ => {}
    }
}

/// Warnings raised since the last call: how many, and the text of the first.
pub fn take_warnings() -> Option<(u64, String)> {
    let count = WARNINGS.swap(0, Ordering::Relaxed);
    let first = FIRST.lock().ok().and_then(|mut f| f.take());
    (count > 0).then(|| (count, first.unwrap_or_default()))
}
