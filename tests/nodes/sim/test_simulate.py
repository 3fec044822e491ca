"""sim._simulate: one simulate interface over both backends, a result continuing from its state."""

from __future__ import annotations

import numpy as np
import pytest

from hairgraph.bench.hc16 import DT, hc16_batch
from hairgraph_nodes.sim._aba_opencl import opencl_available
from hairgraph_nodes.sim._aba_reference import simulate_reference
from hairgraph_nodes.sim._chain_model import (
    State,
)


def test_simulate_picks_a_backend_and_a_result_continues_from_its_state():
    from hairgraph_nodes.sim._simulate import simulate

    model, drive, st = hc16_batch(3)
    kw = dict(dt=DT, steps_per_frame=5, n_frames=2)
    both = simulate(model, drive, st, backend="numpy", **kw)
    assert np.array_equal(both.points, simulate_reference(model, drive, st, **kw).points)
    # a still head: the second frame continued from the first's end state is the same bits
    first = simulate(model, drive, st, backend="numpy", **{**kw, "n_frames": 1})
    again = simulate(model, drive, first.state(), backend="numpy", **{**kw, "n_frames": 1})
    assert np.array_equal(again.points[:, 0], both.points[:, 1])
    assert isinstance(first.state(), State) and first.state().q.shape == (3, 16, 4)
    with pytest.raises(ValueError, match="float64 only"):
        simulate(model, drive, st, backend="numpy", precision="float32", **kw)
    with pytest.raises(ValueError, match="backend"):
        simulate(model, drive, st, backend="cuda", **kw)
    with pytest.raises(ValueError, match="omega0: expected shape"):
        simulate(model, drive, State(st.q, st.omega[:, :3]), backend="numpy", **kw)
    if opencl_available():
        r64 = simulate(model, drive, st, backend="opencl", precision="float64", **kw)
        assert np.abs(r64.points - both.points).max() < 1e-12
        first = simulate(model, drive, st, backend="opencl", precision="float64", **{**kw, "n_frames": 1})
        again = simulate(model, drive, first.state(), backend="opencl", precision="float64", **{**kw, "n_frames": 1})
        # (not the same bits: the start state is normalised exactly, the kernel's q to one Newton step)
        assert np.abs(again.points[:, 0] - r64.points[:, 1]).max() < 1e-13
