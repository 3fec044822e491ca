"""Dask execution: the same bits as a local run, cache reuse, and a worker dying mid-run."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("distributed")

from hairgraph.api import new  # noqa: E402
from hairgraph.cache import DiskCache  # noqa: E402
from hairgraph.distributed import DaskExecutor, chunk_keys  # noqa: E402
from hairgraph.evaluate import Evaluator  # noqa: E402
from tests.support.dask_tasks import square_or_die  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    ex = DaskExecutor(n_workers=2)
    yield ex
    ex.close()


def _sim_graph():
    g = new()
    g.add("mesh.load_head", "head")
    g.add("hair.build_strands", "strands", links=6)
    g.add("impulse.design", "impulses", grid_kinds=["wind", "head_move"], grid_directions=3, grid_strengths=[1.0])
    g.add("sim.batch", "sim", duration=0.5, chunk_designs=1)
    g.connect("head.head", "strands.head")
    g.connect("strands.model", "sim.model")
    g.connect("impulses.impulses", "sim.impulses")
    return g


def test_a_cluster_gives_the_same_bits_as_a_local_run(cluster, tmp_path):
    local = Evaluator(_sim_graph()).pull("sim.db")
    disk = DiskCache(tmp_path / "cache")
    remote_ev = Evaluator(_sim_graph(), disk=disk, executor=cluster)
    progress = []
    remote_ev.subscribe(
        lambda e, i: progress.append(i["message"]) if e == "node_progress" and i["node"] == "sim" else None
    )
    remote = remote_ev.pull("sim.db")
    assert local.n_units == remote.n_units == 12
    for field in ("points", "velocities", "boundary", "head_pose"):
        assert np.array_equal(getattr(local, field), getattr(remote, field)), field
    assert any("dask" in m for m in progress)  # progress shows the cluster's work
    # every chunk computed on a worker is in the shared cache, under its content key
    key = remote_ev.key("sim")
    keys = chunk_keys(key, "designs", 6)
    assert all(disk.get(k) is not None for k in keys)


def test_chunks_cached_by_workers_are_reused(cluster, tmp_path):
    disk = DiskCache(tmp_path / "cache")
    marker = tmp_path / "never"
    items = [(i, str(marker), -1) for i in range(6)]
    keys = [f"{i:064x}" for i in range(6)]
    done = []
    out = cluster.map(
        square_or_die, items, keys=keys, disk=disk, on_done=lambda i, n, value: done.append(i), cancelled=lambda: False
    )
    assert [o["value"] for o in out] == [i * i for i in range(6)]
    # a later run finds every chunk in the cache and submits nothing
    before = cluster.client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks))
    again = cluster.map(
        square_or_die, items, keys=keys, disk=disk, on_done=lambda i, n, value: None, cancelled=lambda: False
    )
    assert [o["value"] for o in again] == [o["value"] for o in out]
    assert cluster.client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks)) <= before


def test_a_worker_dying_mid_run_costs_a_retry_not_the_run(cluster, tmp_path):
    marker = tmp_path / "died"
    items = [(i, str(marker), 3) for i in range(8)]
    out = cluster.map(
        square_or_die,
        items,
        keys=[f"{i + 100:064x}" for i in range(8)],
        disk=None,
        on_done=lambda i, n, value: None,
        cancelled=lambda: False,
    )
    assert marker.exists()  # a worker really died
    assert [o["value"] for o in out] == [i * i for i in range(8)]


def test_wind_demo_on_a_two_worker_cluster_equals_the_local_run(cluster, tmp_path):

    from hairgraph.fileformat import load
    from tests.conftest import ROOT
    from tests.support.small_graphs import shrink

    path = ROOT / "graphs" / "wind_demo.hgraph"

    def run(executor, out):
        g = shrink(load(path), path)
        g.set("sim.chunk_designs", 2)  # several simulation tasks ...
        g.set("toon.chunk_frames", 8)  # ... and several render tasks
        ev = Evaluator(g, out_dir=out, executor=executor, disk=DiskCache(tmp_path / "cache") if executor else None)
        res = ev.evaluate()
        assert res.ok, res.errors
        return res.outputs

    local = run(None, tmp_path / "local")
    remote = run(cluster, tmp_path / "remote")
    for node, port, fields in [
        ("sim", "db", ("points", "velocities", "boundary")),
        ("transition", "animation", ("points", "boundary")),
        ("toon", "frames", ("images",)),
    ]:
        for f in fields:
            assert np.array_equal(getattr(local[node][port], f), getattr(remote[node][port], f)), (node, f)
    a = (tmp_path / "local" / "wind_demo.mp4").stat().st_size
    assert a > 0 and (tmp_path / "remote" / "wind_demo.mp4").exists()
