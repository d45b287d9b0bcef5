//! `dpl`: the command line of the DPL testbed.

mod cli;

use clap::Parser;

/// Mesa's Vulkan device-select layer tries to reach a Wayland display when it enumerates
/// devices and prints `error: XDG_RUNTIME_DIR is invalid or not set` on every headless
/// machine; the renderer enumerates adapters itself, so the layer is switched off unless the
/// user set `NODEVICE_SELECT` (or Mesa's own `MESA_VK_DEVICE_SELECT`) explicitly.
#[allow(unsafe_code)]
fn quiet_mesa_device_select() {
    if std::env::var_os("NODEVICE_SELECT").is_none()
        && std::env::var_os("MESA_VK_DEVICE_SELECT").is_none()
    {
        // SAFETY: runs first thing in `main`, before this process starts any other thread,
        // so nothing can read the environment concurrently.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}

fn main() {
    // Large buffers stay in the heap for reuse (the rationale is in that function).
    dpl_model::host::tune_allocator();
    quiet_mesa_device_select();
    let args = cli::Cli::parse();
    let code = match cli::run(args) {
        Ok(()) => 0,
        Err(err) => {
            eprintln!("error: {err:#}");
            1
        }
    };
    cli::exit(code)
}
