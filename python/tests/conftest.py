"""Fixtures of the Python package's tests: the `dpl` binary (for datasets and a trained
run the tests compare against) and a smoke-trained run."""

import os
import pathlib
import shutil
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def dpl_bin():
    """The `dpl` binary: $DPL_BIN (the Rust test driver sets it), else one built in the
    repository's target directory, else one on PATH."""
    candidates = [os.environ.get("DPL_BIN")]
    candidates += [str(REPO / "target" / p / "dpl") for p in ("debug", "release")]
    candidates.append(shutil.which("dpl"))
    for c in candidates:
        if c and os.path.isfile(c):
            return c
    pytest.fail("no dpl binary: set DPL_BIN or run `cargo build` in the repository")


def run(dpl_bin, *args):
    done = subprocess.run([dpl_bin, *args], capture_output=True, text=True)
    assert done.returncode == 0, f"dpl {' '.join(args)} failed:\n{done.stderr}"
    return done.stdout


@pytest.fixture(scope="session")
def picking_data(dpl_bin, tmp_path_factory):
    """A small picking dataset written by `dpl demos` (6 demonstrations, 16 px)."""
    out = tmp_path_factory.mktemp("data") / "picking"
    run(dpl_bin, "demos", "--task", "picking", "--num", "6", "--image-size", "16",
        "--seed", "3", "--out", str(out))
    return out


@pytest.fixture(scope="session")
def smoke_run(dpl_bin, picking_data, tmp_path_factory):
    """A model (i) trained for one epoch on the small picking dataset by `dpl train`."""
    out = tmp_path_factory.mktemp("runs") / "picking-i"
    run(dpl_bin, "train", "--data", str(picking_data), "--model", "i", "--out", str(out),
        "--epochs", "1", "--set", "train.batch_size=3")
    return out
