"""Where a node's chunks of work run: in this process, or as tasks on a Dask cluster.

A node that splits its work (the batch simulation into chunks of designs, rendering into
chunks of frames) calls ``ctx.map(fn, items)``; the evaluator's executor decides where
each chunk runs. Every chunk has a content-addressed key derived from its node's cache
key and its index, so a chunk computed once (here or on any worker) is read back from
the shared disk cache by later runs instead of being computed again, and a worker that
dies mid-run costs its chunk a retry, not the run. ``fn`` must be a module-level
function and its items plain data (numpy arrays, dataclasses), so results are the same
bits wherever they were computed.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, wait
from concurrent.futures import TimeoutError as FuturesTimeout
from typing import Any

from .cache import DiskCache
from .errors import Cancelled, InputError


def chunk_keys(node_key: str, label: str, n: int) -> list[str]:
    return [hashlib.sha256(f"{node_key}|{label}|{i}/{n}".encode()).hexdigest() for i in range(n)]


class LocalExecutor:
    """Chunks run in this process: one after another on the calling thread (the
    default), or on a pool the node hands over (``pool``: render.toon's GL threads, each
    drawing with a context of its own), several at once."""

    name = "local"

    def map(
        self,
        fn: Callable,
        items: Sequence,
        *,
        keys: list[str],
        disk: DiskCache | None,
        on_done,
        cancelled,
        pool: Executor | None = None,
    ) -> list:
        items = list(items)

        def one(i: int):
            value = disk.get(keys[i]) if disk is not None else None
            if value is None:
                value = fn(items[i])
                if disk is not None:
                    disk.put(keys[i], value)
            return value

        out = []
        if pool is None:
            for i in range(len(items)):
                if cancelled():
                    raise Cancelled("cancelled")
                out.append(one(i))
                on_done(i, len(items), out[i])
            return out
        # On the pool: results, progress and on_done in chunk order, on this thread; a
        # cancel or a failing chunk drops the chunks not started and waits for those
        # running (which may be writing into the node's arrays) before it returns.
        futures = [pool.submit(one, i) for i in range(len(items))]
        try:
            for i, future in enumerate(futures):
                while True:
                    if cancelled():
                        raise Cancelled("cancelled")
                    try:
                        out.append(future.result(timeout=0.05))
                        break
                    except FuturesTimeout:
                        continue
                on_done(i, len(items), out[i])
        finally:
            for future in futures:
                future.cancel()
            wait(futures)
        return out

    def close(self) -> None:
        pass

    def describe(self) -> str:
        return "local"


def _run_chunk(fn, item, key: str, cache_root: str | None):
    """On a worker: the chunk from the shared cache, or computed and stored there."""
    disk = DiskCache(cache_root) if cache_root else None
    if disk is not None:
        hit = disk.get(key)
        if hit is not None:
            return hit
    value = fn(item)
    if disk is not None:
        disk.put(key, value)
    return value


class DaskExecutor:
    """Chunks run as tasks on a Dask cluster: an existing scheduler, or a local cluster."""

    name = "dask"
    RETRIES = 3

    def __init__(self, address: str | None = None, n_workers: int | None = None):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise InputError("distributed execution needs dask.distributed: pip install 'dask[distributed]'") from None
        self._cluster = None
        try:
            if address:
                self.client = Client(address, timeout="20s")
            else:
                # processes, one thread each: the simulation and the renderer hold the GIL
                # and their own OpenCL / GL contexts, which do not share a process well
                self._cluster = LocalCluster(
                    n_workers=n_workers or 2, threads_per_worker=1, processes=True, dashboard_address=None
                )
                self.client = Client(self._cluster)
        except (OSError, TimeoutError, ValueError) as e:
            raise InputError(f"cannot reach the Dask scheduler {address or '(local)'}: {e}") from None

    def map(
        self, fn: Callable, items: Sequence, *, keys: list[str], disk: DiskCache | None, on_done, cancelled
    ) -> list:
        from distributed import as_completed

        out: list[Any] = [None] * len(items)
        pending = {}
        for i, item in enumerate(items):
            hit = disk.get(keys[i]) if disk is not None else None
            if hit is not None:
                out[i] = hit
                on_done(i, len(items), hit)
                continue
            fut = self.client.submit(
                _run_chunk,
                fn,
                item,
                keys[i],
                str(disk.root) if disk is not None else None,
                key=f"hairgraph-{keys[i]}",
                retries=self.RETRIES,
                pure=False,
            )
            pending[fut] = i
        try:
            for fut in as_completed(list(pending)):
                if cancelled():
                    raise Cancelled("cancelled")
                i = pending[fut]
                out[i] = fut.result()
                on_done(i, len(items), out[i])
        finally:
            for fut in pending:
                if not fut.done():
                    fut.cancel()
        return out

    def describe(self) -> str:
        info = self.client.scheduler_info()
        return f"dask at {info.get('address')} with {len(info.get('workers', {}))} workers"

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()
