"""The engine and the node library never import Qt: a farm server has no display."""

from __future__ import annotations

import subprocess
import sys

from tests.conftest import ROOT, cli_env

SCRIPT = """
import sys
import hairgraph, hairgraph_nodes
from hairgraph.catalog import default_registry
from hairgraph.graph import Graph
from hairgraph.evaluate import Evaluator
reg = default_registry()
hairgraph_nodes.node_classes()
g = Graph(reg)
g.add("test.source", "s", value=1.0)
g.add("test.add", "a", k=1.0)
g.connect("s.out", "a.a")
assert Evaluator(g).pull("a.out") == 2.0
qt = [m for m in sys.modules if m.split(".")[0] in ("PySide6", "PyQt5", "PyQt6", "pyqtgraph", "shiboken6")]
print("QT:" + ",".join(qt))
"""


def test_importing_and_running_headless_never_imports_qt():
    res = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=cli_env(), cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "QT:"
