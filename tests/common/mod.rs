//! Running the `dpl` binary as a user does, shared by the integration tests.
#![allow(dead_code)] // Each test file uses its own subset.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

/// Every file under `dir` (relative path → bytes).
pub fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("read dir") {
            let p = e.expect("dir entry").path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p
                    .strip_prefix(dir)
                    .expect("under dir")
                    .display()
                    .to_string();
                out.insert(rel, std::fs::read(&p).expect("read file"));
            }
        }
    }
    out
}

/// Copies the directory tree `from` to `to`.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("create dir");
    for e in std::fs::read_dir(from).expect("read dir") {
        let e = e.expect("dir entry");
        let target = to.join(e.file_name());
        if e.file_type().expect("file type").is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).expect("copy file");
        }
    }
}

/// Runs `dpl` with `args` (no ROS_PACKAGE_PATH from the environment, Mesa's device-select
/// layer quiet).
pub fn dpl(args: &[&str]) -> Output {
    command(args).output().expect("run dpl")
}

/// The `dpl` command with `args`, in the tests' environment, not yet started.
pub fn command(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_dpl"));
    c.args(args)
        .env_remove("ROS_PACKAGE_PATH")
        .env("NODEVICE_SELECT", "1");
    c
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
