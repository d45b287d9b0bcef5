//! The host process's settings that CPU training depends on.

/// Keeps glibc from handing freed memory back to the kernel after every large free.
///
/// A training step allocates and frees the same large buffers (layer outputs of 40–75 MB
/// at batch 160, im2col tiles, the packing buffers `gemm` allocates on every call) many
/// times, from several threads. With glibc's defaults every allocation above 32 MB is a
/// fresh `mmap`, so its pages are faulted in and zeroed again on each use, and freed heap
/// tops are trimmed: measured 3.4 million page faults and ~40 % of the CPU time in the
/// kernel for 12 training steps. Serving large blocks from the heap (`M_MMAP_MAX` = 0;
/// glibc still falls back to `mmap` when the heap cannot grow) keeps that memory in the
/// process for reuse: 0.19 million faults, ~2 % in the kernel, about twice the training
/// throughput (docs/performance.md). The heap is never trimmed (`M_TRIM_THRESHOLD` = −1):
/// a trim threshold of 1 GiB still gave a real epoch — batches of different lengths, a
/// peak heap of ~1.7 GB at 64 px — 5.0 million faults for 12 steps and 18 s per epoch,
/// against 0.5 million and 11.3 s untrimmed (`dpl bench epoch`, docs/performance.md). The
/// process keeps its peak heap until it exits. Variables the user sets
/// (`MALLOC_MMAP_MAX_`, `MALLOC_TRIM_THRESHOLD_`) take precedence.
///
/// The `dpl` binary and the `kernels` example call it first thing in `main`; a program of
/// its own that trains on the CPU should too (the settings apply to the allocations after
/// the call). Elsewhere than glibc on Linux it does nothing.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code)]
pub fn tune_allocator() {
    // −1: never trim (mallopt(3)).
    const TRIM_THRESHOLD: libc::c_int = -1;
    if std::env::var_os("MALLOC_MMAP_MAX_").is_none() {
        // SAFETY: mallopt only sets a parameter of the allocator, under glibc's own arena
        // lock, for the allocations that follow; it touches no memory of the caller's.
        unsafe { libc::mallopt(libc::M_MMAP_MAX, 0) };
    }
    if std::env::var_os("MALLOC_TRIM_THRESHOLD_").is_none() {
        // SAFETY: as above.
        unsafe { libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD) };
    }
}

/// Does nothing here: only glibc's allocator has these thresholds (see the Linux build's
/// documentation).
#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
pub fn tune_allocator() {}
