//! Running work in parallel without letting one piece of it take the rest down: the one
//! thread-pool builder ([`thread_pool`]) and the one panic guard ([`catch_panic`]) that the
//! evaluation, the stress runs and `dpl reproduce` share.

use crate::Error;

/// A rayon pool of `threads` workers (`None`: one per core).
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, Error> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| Error::Run(format!("thread pool: {e}")))
}

/// Runs `f`, turning a panic into `Err` with the panic's message, so that a fault ends only
/// the episode or job it happened in.
///
/// ```
/// let caught = dpl_testbed::parallel::catch_panic(|| -> u8 { panic!("episode {}", 4) });
/// assert_eq!(caught.unwrap_err(), "episode 4");
/// assert_eq!(dpl_testbed::parallel::catch_panic(|| 7), Ok(7));
/// ```
pub fn catch_panic<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|p| panic_message(&*p))
}

/// The message of a caught panic.
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_string()))
        .unwrap_or_else(|| "panic without a message".into())
}
