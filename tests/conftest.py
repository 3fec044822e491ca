"""Shared fixtures: a registry with the counting test nodes, and the CLI in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hairgraph.registry import Registry
from tests.support import counting_pack

ROOT = Path(__file__).resolve().parents[1]
TEST_PACK = "tests.support.counting_pack:node_classes"

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


@pytest.fixture
def registry() -> Registry:
    r = Registry()
    for cls in counting_pack.node_classes():
        r.register(cls)
    return r


@pytest.fixture
def counter(tmp_path):
    path = tmp_path / "counts.txt"

    def read():
        return counting_pack.counts(path)

    read.path = str(path)
    return read


def cli_env(tmp_path=None, **extra) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["HAIRGRAPH_NODE_PACKS"] = TEST_PACK
    if tmp_path is not None:
        env["HAIRGRAPH_CACHE_DIR"] = str(tmp_path / "cache")
    env.update(extra)
    return env


@pytest.fixture
def run_cli(tmp_path):
    """Run ``hairgraph ARGS`` in a fresh process (as a user does); returns CompletedProcess."""

    def run(*args, timeout=120, cwd=None, **env):
        return subprocess.run(
            [sys.executable, "-m", "hairgraph.cli", *map(str, args)],
            capture_output=True,
            text=True,
            timeout=timeout,
            cwd=cwd or tmp_path,
            env=cli_env(tmp_path, **env),
        )

    return run
