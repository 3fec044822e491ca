"""sim._opencl_check: a device that lists, builds a trivial kernel and then dies on the chain
kernel is kept out, for the reason its check gave, and the verdict is remembered per device."""

from __future__ import annotations

import json
import sys
from types import SimpleNamespace

import pytest

from hairgraph_nodes.sim import _opencl_check
from tests.support.chains import needs_cl

pytest.importorskip("pyopencl")


def _fake_device(driver="3.0-rc2"):
    platform = SimpleNamespace(name="Portable Computing Language", version="OpenCL 3.0 PoCL 3.0-rc2")
    return SimpleNamespace(platform=platform, name="pthread-AMD EPYC", version="OpenCL 3.0", driver_version=driver)


@pytest.fixture
def verdicts(tmp_path, monkeypatch):
    path = tmp_path / "opencl-checks.json"
    monkeypatch.setattr(_opencl_check, "verdicts_path", lambda: path)
    return path


def _child(monkeypatch, code: str):
    calls = []

    def command(pi, di):
        calls.append((pi, di))
        return [sys.executable, "-c", code]

    monkeypatch.setattr(_opencl_check, "_child_command", command)
    return calls


ABORT = "import os, sys; sys.stderr.write('LLVM ERROR: Cannot emit physreg copy instruction\\n'); os.abort()"


def test_a_check_that_aborts_rejects_the_device_with_the_compilers_words_and_is_remembered(verdicts, monkeypatch):
    calls = _child(monkeypatch, ABORT)
    why = _opencl_check.device_verdict(_fake_device(), 1, 0)
    assert calls == [(1, 0)]
    assert "signal 6" in why and "LLVM ERROR: Cannot emit physreg copy instruction" in why
    (entry,) = json.loads(verdicts.read_text()).values()
    assert entry == {"ok": False, "why": why}
    # the next process asks the file, not a child
    assert _opencl_check.device_verdict(_fake_device(), 1, 0) == why and len(calls) == 1
    # a new driver is a new device: checked again
    _child(monkeypatch, 'print(\'{"ok": true, "why": null}\')')
    assert _opencl_check.device_verdict(_fake_device(driver="3.1"), 1, 0) is None
    assert len(json.loads(verdicts.read_text())) == 2


def test_a_verdict_printed_before_the_driver_dies_at_exit_still_rejects(verdicts, monkeypatch):
    _child(monkeypatch, 'import os; print(\'{"ok": true, "why": null}\', flush=True); os.abort()')
    assert "signal 6" in _opencl_check.device_verdict(_fake_device(), 0, 0)
    _child(monkeypatch, 'print(\'{"ok": false, "why": "0.5 m from the numpy reference"}\')')
    assert _opencl_check.device_verdict(_fake_device("x"), 0, 0) == "0.5 m from the numpy reference"


def test_a_damaged_verdict_file_is_checked_again_and_rewritten(verdicts, monkeypatch):
    verdicts.write_text("{not json")
    calls = _child(monkeypatch, 'print(\'{"ok": true, "why": null}\')')
    assert _opencl_check.device_verdict(_fake_device(), 0, 0) is None and calls
    assert list(json.loads(verdicts.read_text()).values()) == [{"ok": True, "why": None}]


@needs_cl
def test_the_chosen_device_passes_the_check_in_this_process_too():
    # the child's check, run here on the device the simulation uses: every feature, both precisions
    from hairgraph_nodes.sim._aba_opencl import default_device

    assert _opencl_check.run_check(default_device()) is None
