"""Shared fixtures of the Python package's tests (tiny images: they run in `make test`)."""

import os
import shutil
import subprocess

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
SCENE = "builtin:cornell-sockets"
#: Small settings every test shares (32x32, few VPLs).
SMALL = dict(width=32, height=32, spp=2, indirect=2000, seed=7)


def cli_binary():
    """The `lightcuts` binary `cargo build --release` made (LIGHTCUTS_CLI overrides)."""
    p = os.environ.get("LIGHTCUTS_CLI") or os.path.join(ROOT, "target", "release", "lightcuts")
    return p if os.path.exists(p) else shutil.which("lightcuts")


@pytest.fixture
def cli():
    p = cli_binary()
    if p is None:
        pytest.skip("the lightcuts binary is not built (cargo build --release -p lightcuts-cli)")
    return lambda *args: subprocess.run([p, *args], check=True, capture_output=True, text=True)
