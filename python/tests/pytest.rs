//! The Python package's tests (pytest, `python/tests/*.py`), run against the extension
//! that `cargo test --workspace` built beside this test: the library's `cdylib` is built
//! with the test build's own dependencies (this file never links it, so no interpreter
//! symbols are needed), costing one crate and a link rather than a second release build.
//!
//! Needs `python3` with gymnasium, numpy, pytest and pyarrow (`.ci/run` installs them); set
//! `DPL_SKIP_PYTHON_TEST=1` to skip it on a machine without them.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The build's output directory (`target/<profile>`): this test runs from its `deps/`.
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().and_then(Path::parent).unwrap().to_path_buf()
}

/// The extension module cargo built for this test: the library's `cdylib`.
fn extension() -> PathBuf {
    let dir = profile_dir();
    [dir.join("deps/lib_core.so"), dir.join("lib_core.so")]
        .into_iter()
        .find(|p| p.exists())
        .unwrap_or_else(|| panic!("no lib_core.so under {}", dir.display()))
}

/// The package as Python imports it: the sources beside the extension, named for the
/// stable ABI.
fn package(root: &Path, extension: &Path) {
    let pkg = root.join("dpl_testbed");
    std::fs::create_dir_all(&pkg).unwrap();
    for entry in std::fs::read_dir(repo().join("python/dpl_testbed")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "py") {
            std::fs::copy(&path, pkg.join(path.file_name().unwrap())).unwrap();
        }
    }
    std::fs::copy(extension, pkg.join("_core.abi3.so")).unwrap();
}

fn python_has_the_test_tools() -> Result<(), String> {
    let out = Command::new("python3")
        .args(["-c", "import gymnasium, numpy, pytest, pyarrow"])
        .output()
        .map_err(|e| format!("python3 does not run: {e}"))?;
    if out.status.success() {
        return Ok(());
    }
    Err(String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn the_python_package_passes_its_tests() {
    if std::env::var("DPL_SKIP_PYTHON_TEST").is_ok_and(|v| v == "1") {
        eprintln!("DPL_SKIP_PYTHON_TEST=1: the Python package's tests are skipped");
        return;
    }
    if let Err(e) = python_has_the_test_tools() {
        panic!(
            "the Python tests need python3 with gymnasium, numpy, pytest and pyarrow \
             (`pip install gymnasium numpy pytest pyarrow`, or DPL_SKIP_PYTHON_TEST=1): {e}"
        );
    }
    let extension = extension();
    let tmp = tempfile::tempdir().unwrap();
    package(tmp.path(), &extension);
    let out = Command::new("python3")
        .current_dir(repo())
        .args([
            "-m",
            "pytest",
            "python/tests",
            "-q",
            "-p",
            "no:cacheprovider",
        ])
        .env("PYTHONPATH", tmp.path())
        .env("DPL_BIN", profile_dir().join("dpl"))
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{text}");
    assert!(out.status.success(), "pytest failed:\n{text}");
}
