//! Learner threads. With `--threads 2` a helper thread takes one of the two critics in every
//! batched product of the twin critics (`vendor/burn-ndarray/PATCH.md` 5): the calling thread
//! multiplies batch 0, the helper batch 1, each with the same single sgemm call as before,
//! so the arithmetic does not change. With one thread nothing is started.
//!
//! The helper spins between products rather than sleeping: a product takes 0.1–0.4 ms, and
//! waking a sleeping thread on this VM costs about as much (measured with a rayon pool, whose
//! workers sleep between jobs: 10.0–10.6 against 10.7–11.5 ms per gradient step). After a
//! millisecond without work (an episode reset, an evaluation) it parks, and the next product
//! unparks it.

use std::cell::UnsafeCell;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering::SeqCst};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use burn_ndarray::{BatchRunner, set_batch_runner};

use crate::error::{Error, Result};

/// The largest `--threads` accepted: a twin critic has two batches to split.
pub const MAX_LEARNER_THREADS: usize = 2;

/// A learner thread count is 1 or `MAX_LEARNER_THREADS`.
pub fn check_learner_threads(threads: usize) -> Result<()> {
    if threads == 0 || threads > MAX_LEARNER_THREADS {
        return Err(Error::Invalid(format!(
            "--threads must be 1 or {MAX_LEARNER_THREADS}, got {threads}"
        )));
    }
    Ok(())
}

/// Run `f` with `threads` learner threads (1: everything on this thread).
pub fn with_learner_threads<T>(threads: usize, f: impl FnOnce() -> T) -> Result<T> {
    check_learner_threads(threads)?;
    if threads == 1 {
        return Ok(f());
    }
    let helper = Arc::new(SpinHelper::start()?);
    set_batch_runner(Some(helper.clone()));
    let _installed = Installed(helper);
    Ok(f())
}

/// Uninstalls and stops the helper when the run ends, by return or by panic.
struct Installed(Arc<SpinHelper>);

impl Drop for Installed {
    fn drop(&mut self) {
        set_batch_runner(None);
        self.0.stop();
    }
}

const IDLE: u8 = 0;
const CLAIMED: u8 = 1;
const READY: u8 = 2;
const DONE: u8 = 3;
const STOP: u8 = 4;

/// Batches multiplied on a helper thread since the process started (for tests and benches).
static HELPER_BATCHES: AtomicU64 = AtomicU64::new(0);

/// How many product batches helper threads have multiplied so far in this process.
pub fn helper_batches() -> u64 {
    HELPER_BATCHES.load(SeqCst)
}

/// How long the helper spins without work before it parks.
const SPIN_BEFORE_PARK: Duration = Duration::from_millis(1);

/// A job handed to the helper: run `block(b)` for `b` in `lo..hi`. The pointer is to the
/// caller's closure, which outlives the job: the caller waits for `DONE` before returning.
struct Job {
    block: *const (dyn Fn(usize) + Sync),
    lo: usize,
    hi: usize,
}

struct Shared {
    state: AtomicU8,
    /// Written by the caller between `CLAIMED` and `READY`, read by the helper after `READY`.
    job: UnsafeCell<Option<Job>>,
    parked: AtomicBool,
    panicked: AtomicBool,
}

// SAFETY: `job` is only touched under the state protocol above (one writer, then one reader,
// ordered by the SeqCst stores and loads of `state`); the closure it points to is `Sync`.
unsafe impl Sync for Shared {}
unsafe impl Send for Shared {}

pub struct SpinHelper {
    shared: Arc<Shared>,
    thread: std::sync::Mutex<Option<JoinHandle<()>>>,
}

impl SpinHelper {
    fn start() -> Result<Self> {
        let shared = Arc::new(Shared {
            state: AtomicU8::new(IDLE),
            job: UnsafeCell::new(None),
            parked: AtomicBool::new(false),
            panicked: AtomicBool::new(false),
        });
        let inner = shared.clone();
        let thread = thread::Builder::new()
            .name("pegrl-learner-1".into())
            .spawn(move || helper_loop(&inner))
            .map_err(|e| Error::Invalid(format!("cannot start a learner thread: {e}")))?;
        Ok(Self {
            shared,
            thread: std::sync::Mutex::new(Some(thread)),
        })
    }

    /// Stop the helper once it is idle: a caller that took the runner before it was
    /// uninstalled may still be waiting for its batches.
    fn stop(&self) {
        let state = &self.shared.state;
        spin_until(|| state.compare_exchange(IDLE, STOP, SeqCst, SeqCst).is_ok());
        let handle = self.thread.lock().ok().and_then(|mut t| t.take());
        if let Some(handle) = handle {
            handle.thread().unpark();
            let _ = handle.join();
        }
    }

    fn unpark_helper(&self) {
        if self.shared.parked.load(SeqCst)
            && let Ok(t) = self.thread.lock()
            && let Some(t) = t.as_ref()
        {
            t.thread().unpark();
        }
    }
}

impl BatchRunner for SpinHelper {
    fn run(&self, batches: usize, block: &(dyn Fn(usize) + Sync)) {
        let s = &self.shared;
        let claimed = !s.panicked.load(SeqCst)
            && s.state
                .compare_exchange(IDLE, CLAIMED, SeqCst, SeqCst)
                .is_ok();
        if !claimed {
            // Busy (another thread's product), stopped or broken: all batches here.
            (0..batches).for_each(block);
            return;
        }
        let mid = batches / 2;
        // SAFETY: the lifetime is erased for the hand-over only; this function does not
        // return before the helper has set DONE, so the closure outlives its use.
        let block_static: *const (dyn Fn(usize) + Sync) = unsafe { std::mem::transmute(block) };
        // SAFETY: CLAIMED gives this thread sole access to `job` until READY.
        unsafe {
            *s.job.get() = Some(Job {
                block: block_static,
                lo: mid,
                hi: batches,
            });
        }
        s.state.store(READY, SeqCst);
        self.unpark_helper();
        // Even if this half panics, the helper must be done with the closure and the output
        // before this frame unwinds.
        let own = catch_unwind(AssertUnwindSafe(|| (0..mid).for_each(block)));
        spin_until(|| s.state.load(SeqCst) == DONE);
        s.state.store(IDLE, SeqCst);
        if let Err(panic) = own {
            std::panic::resume_unwind(panic);
        }
        // Its batches were not all written: the product cannot be used.
        assert!(
            !s.panicked.load(SeqCst),
            "the learner helper thread panicked"
        );
    }
}

/// Spin until `done()`, yielding now and then so a descheduled helper gets the core.
fn spin_until(done: impl Fn() -> bool) {
    let mut spins = 0u32;
    while !done() {
        spins = spins.wrapping_add(1);
        if spins.is_multiple_of(4096) {
            thread::yield_now();
        } else {
            std::hint::spin_loop();
        }
    }
}

fn helper_loop(s: &Shared) {
    let mut idle_since = Instant::now();
    loop {
        match s.state.load(SeqCst) {
            STOP => return,
            READY => {
                // SAFETY: READY means the caller has written the job and waits for DONE.
                let job = unsafe { (*s.job.get()).take() };
                if let Some(job) = job {
                    // SAFETY: the caller keeps the closure alive until DONE (see `run`).
                    let block = unsafe { &*job.block };
                    let ran = catch_unwind(AssertUnwindSafe(|| (job.lo..job.hi).for_each(block)));
                    if ran.is_err() {
                        s.panicked.store(true, SeqCst);
                    }
                    HELPER_BATCHES.fetch_add((job.hi - job.lo) as u64, SeqCst);
                }
                s.state.store(DONE, SeqCst);
                idle_since = Instant::now();
            }
            _ if idle_since.elapsed() > SPIN_BEFORE_PARK => {
                s.parked.store(true, SeqCst);
                if s.state.load(SeqCst) == IDLE {
                    thread::park_timeout(Duration::from_millis(100));
                }
                s.parked.store(false, SeqCst);
                // `idle_since` stays: with no job, straight back to sleep.
            }
            _ => std::hint::spin_loop(),
        }
    }
}
