//! `dpl`: the command line of the DPL testbed.

mod cli;

use clap::Parser;

/// Keeps glibc from handing freed memory back to the kernel after every large free.
///
/// A training step allocates and frees the same large buffers (layer outputs of 40–75 MB
/// at batch 160, im2col tiles, the packing buffers `gemm` allocates on every call) many
/// times, from several threads. With glibc's defaults every allocation above 32 MB is a
/// fresh `mmap`, so its pages are faulted in and zeroed again on each use, and freed heap
/// tops are trimmed: measured 3.4 million page faults and ~40 % of the CPU time in the
/// kernel for 12 training steps. Serving large blocks from the heap (`M_MMAP_MAX` = 0;
/// glibc still falls back to `mmap` when the heap cannot grow) and trimming it only above
/// 1 GiB keeps that memory in the process for reuse: 0.19 million faults, ~2 % in the
/// kernel, about twice the training throughput (docs/performance.md). The process keeps
/// its peak heap (~0.7 GB for `dpl bench train`) until it exits. Variables the user sets
/// (`MALLOC_MMAP_MAX_`, `MALLOC_TRIM_THRESHOLD_`) take precedence.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code)]
fn tune_allocator() {
    const TRIM_THRESHOLD: libc::c_int = 1 << 30;
    if std::env::var_os("MALLOC_MMAP_MAX_").is_none() {
        // SAFETY: mallopt only sets an allocator parameter; it runs first thing in `main`,
        // before this process starts any other thread.
        unsafe { libc::mallopt(libc::M_MMAP_MAX, 0) };
    }
    if std::env::var_os("MALLOC_TRIM_THRESHOLD_").is_none() {
        // SAFETY: as above.
        unsafe { libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD) };
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn tune_allocator() {}

fn main() -> std::process::ExitCode {
    tune_allocator();
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
