"""Shared fixtures: the command-line binary the Python package is compared with."""

import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]


def cli_path() -> pathlib.Path:
    """The `aeroscrew` binary: $AEROSCREW_BIN, else the workspace's target/{release,debug}."""
    env = os.environ.get("AEROSCREW_BIN")
    if env:
        return pathlib.Path(env)
    for profile in ("release", "debug"):
        p = REPO / "target" / profile / "aeroscrew"
        if p.exists():
            return p
    raise RuntimeError(
        "no `aeroscrew` binary: build it (`cargo build --release -p aeroscrew`) or set AEROSCREW_BIN"
    )


@pytest.fixture(scope="session")
def cli():
    """Run the CLI; returns the CompletedProcess (text)."""
    exe = cli_path()
    assert exe.exists(), f"{exe} does not exist"

    def run(*args, check=True):
        out = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True)
        if check:
            assert out.returncode in (0, 1), f"{args}: exit {out.returncode}\n{out.stderr}"
        return out

    return run
