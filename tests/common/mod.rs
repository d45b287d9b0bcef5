//! Running the `dpl` binary as a user does, shared by the integration tests.
#![allow(dead_code)] // Each test file uses its own subset.

use std::process::{Command, Output};

/// Runs `dpl` with `args` (no ROS_PACKAGE_PATH from the environment, Mesa's device-select
/// layer quiet).
pub fn dpl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dpl"))
        .args(args)
        .env_remove("ROS_PACKAGE_PATH")
        .env("NODEVICE_SELECT", "1")
        .output()
        .expect("run dpl")
}

/// Runs a command that must succeed; returns stdout.
pub fn ok(args: &[&str]) -> String {
    let out = dpl(args);
    assert!(
        out.status.success(),
        "dpl {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8 output")
}

/// Runs a command that must fail without panicking; returns stderr after checking it
/// names every needle.
pub fn fails(args: &[&str], needles: &[&str]) -> String {
    let out = dpl(args);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "dpl {args:?} should fail");
    assert!(
        !stderr.contains("panicked"),
        "dpl {args:?} panicked: {stderr}"
    );
    for n in needles {
        assert!(
            stderr.contains(n),
            "dpl {args:?}: `{stderr}` should mention `{n}`"
        );
    }
    stderr
}
