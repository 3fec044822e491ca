"""Every example graph in graphs/ validates and runs headless through the CLI.

A graph may name smaller settings for the test suite in its ``ui.test_overrides``
({"node.param": value}); they are passed as ``--set`` exactly as a user would.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.conftest import ROOT
from tests.support.small_graphs import set_args

GRAPHS = sorted((ROOT / "graphs").glob("*.hgraph"))


def test_there_are_example_graphs():
    assert GRAPHS


@pytest.mark.parametrize("path", GRAPHS, ids=[p.stem for p in GRAPHS])
def test_example_graph_runs_headless(run_cli, tmp_path, path: Path):
    assert run_cli("validate", path).returncode == 0
    out = tmp_path / "out"
    res = run_cli("run", path, "--out", out, "--no-cache", *set_args(path), timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    report = json.loads((out / "report.json").read_text())
    assert report["nodes"] and not report.get("errors")
