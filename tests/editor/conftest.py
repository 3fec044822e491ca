"""Fixtures for the editor tests: an offscreen Qt, a registry of small counting nodes,
and a MainWindow with its settings and recovery folder in the test's tmp_path."""

from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("HAIRGRAPH_EDITOR_QUIET", "1")

import pytest  # noqa: E402

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

import hairgraph.editor  # noqa: E402,F401
from hairgraph.registry import Registry  # noqa: E402


@pytest.fixture
def test_registry(registry) -> Registry:
    """The counting test nodes (tests/conftest.py's ``registry``), under the editor tests' name."""
    return registry


@pytest.fixture
def make_window(qtbot, tmp_path):
    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QMessageBox

    from hairgraph.editor import theme
    from hairgraph.editor.app import MainWindow

    made = []

    def make(registry=None, **kw):
        from PySide6.QtWidgets import QApplication

        theme.apply(QApplication.instance())
        settings = QSettings(str(tmp_path / "settings.ini"), QSettings.IniFormat)
        w = MainWindow(registry=registry, settings=settings, recovery_dir=tmp_path / "recovery", **kw)
        # pytest-qt closes its widgets before fixtures are torn down: never block on a prompt.
        w.ask = lambda *a: QMessageBox.Discard
        qtbot.addWidget(w)
        w.show()
        made.append(w)
        return w

    yield make
    for w in made:
        w.worker.stop()
    # Collect this test's windows now, with no worker running: a collection of them during
    # the next test's evaluation (its worker thread busy) crashed Python 3.11 + PySide6.
    import gc

    gc.collect()
