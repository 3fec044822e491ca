"""The lazy, pull-based evaluator: cache keys, caches, timing, errors, progress.

This module owns turning "give me node.port" into the fewest computes. A node's cache
key is derived here, never by the node author: SHA-256 over its type id and version,
its canonical parameter values, its declared outside-state fingerprint, and its
upstream nodes' keys (never over big arrays). Keys are memoised per node and
forgotten only for what a graph change dirties (the node and its descendants), so an
unchanged re-evaluation costs a dictionary lookup per requested output. A pull walks
upstream only until it meets a cached value (memory first, then disk). A failing node
reports its id and reason; everything that does not depend on it still evaluates.

An evaluation may ask for some shot frames only (``frames``), as Houdini cooks the
frames asked for: frame-aware nodes (``NodeType.frame_aware``: the transition's poses,
meshes, drawings, exported frames) then compute just those, and the keys of those nodes
and of everything downstream of them name the frames, so a partial result never stands
in for a whole one. A node that shows other frames of its input than it makes (a hold:
``NodeType.input_frames``) asks its inputs for those, as Gaffer's TimeWarp changes the
context upstream. Frame-aware nodes keep their work per frame (``EvalContext.
lookup_piece``), so the whole shot after a range (or a range after the whole shot)
reuses every frame already made; their whole outputs are kept in memory only, as the
pieces are what the disk holds.

A node's warnings describe its result, so they are kept with it: under a key of their
own beside the output's (memory and disk), given back with a cached result (its stats'
``warnings``, and ``node_warning`` events marked ``cached``), and, for a node the walk
did not need because everything after it came from a cache, given back too
(``EvalResult.kept_warnings``): a re-run of an unchanged graph still says that a stroke
could not be followed.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .cache import DiskCache, MemoryCache
from .context import EvalContext
from .errors import Cancelled, GraphError, HairgraphError, NodeFailed, NodeInputError

if TYPE_CHECKING:  # the evaluator reads a graph through its methods; graph.py imports this module
    from .graph import Graph

KEY_SCHEME = "hgkey1"


NODE_THREADS_ENV = "HAIRGRAPH_NODE_THREADS"
# A node starts beside another once that one has run this long: well above the GIL's
# switch interval (5 ms), or a node that only waited for the GIL would look long.
BESIDE_AFTER_S = 0.02


def default_node_threads() -> int:
    """Nodes computed at once: $HAIRGRAPH_NODE_THREADS, else 2 (1 on one core). Two,
    not one per core: the nodes that take the time (drawings, the simulation, the
    encoders) each run on every core already; a second node fills the gaps of the
    first (its Python, its waits on the disk) and overlaps independent exports."""
    raw = os.environ.get(NODE_THREADS_ENV, "").strip()
    if raw:
        try:
            n = int(raw)
        except ValueError:
            raise GraphError(f"${NODE_THREADS_ENV} must be a whole number, not {raw!r}") from None
        if n < 1:
            raise GraphError(f"${NODE_THREADS_ENV} must be at least 1, not {n}")
        return n
    return min(2, os.cpu_count() or 1)


class NodeStatus(StrEnum):
    """What one evaluation did with a node (the report's and the editor's one vocabulary)."""

    COMPUTED = "computed"  # its compute ran now
    MEMORY = "memory"  # served from the in-memory cache
    DISK = "disk"  # served from the disk cache
    FAILED = "failed"  # its compute raised (``error``; ``bad_input`` when it refused its input)
    INCOMPLETE = "incomplete"  # a required input is not connected
    BLOCKED = "blocked"  # not computed: a node upstream of it failed


CACHE_HITS = (NodeStatus.MEMORY, NodeStatus.DISK)


@dataclass(slots=True)
class NodeStats:
    id: str
    type: str
    seconds: float = 0.0
    status: NodeStatus = NodeStatus.COMPUTED
    error: str | None = None
    warnings: list[str] = field(default_factory=list)
    bad_input: bool = False  # the node refused its data or files (NodeInputError), no bug
    pieces: dict | None = None  # a frame-aware node's per-frame pieces: {"reused": n, "computed": m}

    @property
    def cached(self) -> str | None:
        """ "memory" or "disk" when served from a cache, else None."""
        return self.status.value if self.status in CACHE_HITS else None

    @property
    def failed_here(self) -> bool:
        """The node itself failed or lacks an input (not merely blocked by one upstream)."""
        return self.status in (NodeStatus.FAILED, NodeStatus.INCOMPLETE)

    def as_report(self) -> dict:
        d = {
            "id": self.id,
            "type": self.type,
            "status": self.status.value,
            "seconds": round(self.seconds, 6),
            "cached": self.cached is not None,
        }
        if self.cached:
            d["cache"] = self.cached
        if self.error:
            d["error"] = self.error
        if self.warnings:
            d["warnings"] = list(self.warnings)
        if self.pieces and any(self.pieces.values()):
            d["per_frame"] = {"reused": int(self.pieces["reused"]), "computed": int(self.pieces["computed"])}
        return d


@dataclass
class EvalResult:
    """What one evaluation produced: the requested values and what every visited node did."""

    values: dict[tuple[str, str], Any]
    stats: dict[str, NodeStats]
    errors: dict[str, str]
    outputs: dict[str, dict[str, Any]]  # node id -> all of its outputs, for nodes visited
    frames: tuple[int, ...] | None = None  # the shot frames asked for; None: the whole shot
    # node id -> the warnings its last compute gave, for nodes upstream of a cached
    # result that this evaluation did not visit (their results are in what it reused)
    kept_warnings: dict[str, list[str]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.errors

    def failed_roots(self) -> list[str]:
        """Nodes that failed themselves (or lack an input), sorted: what to report
        first; the nodes they blocked are not among them."""
        return sorted(nid for nid in self.errors if nid in self.stats and self.stats[nid].failed_here)


def _freeze(value: Any) -> Any:
    """Make arrays in a node's outputs read-only: a downstream node that writes into
    its input would otherwise silently corrupt the cached value."""
    if isinstance(value, np.ndarray):
        value.flags.writeable = False
    elif hasattr(value, "__dataclass_fields__"):
        for name in value.__dataclass_fields__:
            v = getattr(value, name)
            if isinstance(v, np.ndarray):
                v.flags.writeable = False
    elif isinstance(value, dict):
        for v in value.values():
            _freeze(v)
    elif isinstance(value, (list, tuple)):
        for v in value:
            if isinstance(v, np.ndarray):
                v.flags.writeable = False
    return value


class Evaluator:
    """Evaluates one graph, lazily, with memoised keys and two caches.

    listeners get ``(event, info)``: node_started, node_progress (fraction, message),
    node_finished (stats), node_failed (stats), node_cached (stats), node_warning.
    """

    def __init__(
        self,
        graph: Graph,
        *,
        memory: MemoryCache | None = None,
        disk: DiskCache | None | bool = None,
        out_dir: str | Path | None = None,
        base_dir: str | Path | None = None,
        executor=None,
        node_threads: int | None = None,
        write_behind: bool = False,
    ):
        self.graph = graph
        self.memory = memory if memory is not None else MemoryCache()
        self.disk = None if disk in (None, False) else disk
        self.out_dir = Path(out_dir) if out_dir else None
        self.executor = executor  # None: chunks run here (see hairgraph.distributed)
        self._base_dir = Path(base_dir) if base_dir else None
        self._keys: dict[str, str] = {}
        self._fingerprints: dict[str, Any] = {}
        self._fp_nodes: list[str] = []
        self._fp_revision = -1
        self._frame_dependent: set[str] = set()
        self._fd_revision = -1
        self._frames: tuple[int, ...] | None = None
        self._node_frames: dict[str, tuple[int, ...] | None] = {}
        self._topo: tuple[int, list[str]] = (-1, [])
        self.cancel_event = threading.Event()
        self._listeners: list[Callable[[str, dict], None]] = []
        self._unheard = 0  # inside ``unheard()``: no events
        self._unsubscribe = graph.subscribe(self._on_graph_change)
        self.compute_counts: dict[str, int] = {}
        # warnings kept by the key of the output they came with, () where there are none
        # (see _keep_warnings); the last walk's warnings of nodes it did not visit
        self._warnings: dict[str, tuple[str, ...]] = {}
        self._n_warned = 0  # how many of those are not ()
        self._warnings_lock = threading.Lock()  # nodes computing at once keep theirs
        self._unvisited_warnings: tuple = (None, {})
        # (node, input) -> value for inputs fed from outside (a subgraph preset's
        # exposed inputs); only used by evaluators that have no shared cache.
        self.feeds: dict[tuple[str, str], Any] = {}
        # how many nodes compute at once (see _run_concurrently); 1: one after another
        self.node_threads = default_node_threads() if node_threads is None else max(1, int(node_threads))
        # Results go to the disk cache on its writer thread (``DiskCache.put_later``), the
        # nodes after them not waiting; whoever reads the disk after evaluating (a
        # pruning, another process) calls ``disk.flush()`` first. False: each stored
        # before the next node starts.
        self.write_behind = bool(write_behind)

    # wiring ----------------------------------------------------------------------------
    @property
    def base_dir(self) -> Path:
        if self._base_dir is not None:
            return self._base_dir
        return Path(self.graph.path).parent if self.graph.path else Path.cwd()

    def subscribe(self, listener: Callable[[str, dict], None]) -> None:
        self._listeners.append(listener)

    @contextlib.contextmanager
    def unheard(self):
        """Evaluations inside tell the listeners nothing: a read of the caches after a run
        (its report's matches) is not part of the run, and its cached results' warnings
        were said already."""
        self._unheard += 1
        try:
            yield self
        finally:
            self._unheard -= 1

    def _emit(self, event: str, **info) -> None:
        if self._unheard:
            return
        for fn in list(self._listeners):
            fn(event, info)

    def _on_graph_change(self, event: str, info: dict) -> None:
        if event == "node_renamed":  # same node, same key: only the id it is filed under moves
            for memo in (self._keys, self._fingerprints):
                if info["old"] in memo:
                    memo[info["node"]] = memo.pop(info["old"])
        for nid in info.get("dirty", ()):
            self._keys.pop(nid, None)

    def close(self) -> None:
        self._unsubscribe()

    def cancel(self) -> None:
        self.cancel_event.set()

    # keys ------------------------------------------------------------------------------
    def _refresh_fingerprints(self) -> None:
        """Outside state (files) can change between pulls: ask the nodes that declared a
        fingerprint, and dirty what is downstream of any that changed."""
        g = self.graph
        if self._fp_revision != g.revision:
            self._fp_nodes = [nid for nid, n in g.nodes.items() if n.type.fingerprint is not None]
            self._fp_revision = g.revision
        for nid in self._fp_nodes:
            n = g.nodes[nid]
            ctx = EvalContext(nid, base_dir=self.base_dir, out_dir=self.out_dir)
            try:
                fp = n.type.fingerprint(n.type.instantiate(), dict(n.params), ctx)
            except Exception as e:  # the compute will report it properly
                fp = {"fingerprint_error": f"{type(e).__name__}: {e}", "t": time.time_ns()}
            if self._fingerprints.get(nid, object()) != fp:
                self._fingerprints[nid] = fp
                for d in g.downstream(nid):
                    self._keys.pop(d, None)

    def key(self, node_id: str) -> str:
        """The node's cache key (memoised until something upstream changes)."""
        k = self._keys.get(node_id)
        if k is not None:
            return k
        g = self.graph
        # iterative post-order: a 10,000-node chain must not hit Python's recursion limit
        stack = [node_id]
        while stack:
            nid = stack[-1]
            if nid in self._keys:
                stack.pop()
                continue
            pending = [e.src for e in g.input_edges(nid) if e.src not in self._keys]
            if pending:
                stack.extend(pending)
                continue
            stack.pop()
            n = g.nodes[nid]
            t = n.type
            doc = [
                KEY_SCHEME,
                t.type_id,
                t.version,
                t.content_hash,
                n.params,
                self._fingerprints.get(nid),
                [[e.dst_port, self._keys[e.src], e.src_port] for e in g.input_edges(nid)],
            ]
            if t.side_effect:  # the same export into another folder is another side effect
                doc.append(str(self.out_dir.resolve()) if self.out_dir else None)
            blob = json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
            self._keys[nid] = hashlib.sha256(blob.encode()).hexdigest()
        return self._keys[node_id]

    def _frame_key(self, node_id: str) -> str:
        """The key a node's output is cached under in this evaluation: its key, and for
        a frame request the frames too where the node or anything upstream of it is
        frame-aware (its output then holds only those frames)."""
        k = self.key(node_id)
        frames = self._node_frames.get(node_id, self._frames)
        if frames is None:
            return k
        g = self.graph
        if self._fd_revision != g.revision:
            aware = [nid for nid, n in g.nodes.items() if n.type.frame_aware]
            self._frame_dependent = set(aware).union(*(g.downstream(nid) for nid in aware)) if aware else set()
            self._fd_revision = g.revision
        if node_id not in self._frame_dependent:
            return k
        from .frame_set import format_frames

        return hashlib.sha256(f"{k}|frames|{format_frames(frames)}".encode()).hexdigest()

    def _frames_per_node(self, targets: list[str]) -> dict[str, tuple[int, ...] | None]:
        """The shot frames each node is evaluated for: the request's at the targets and,
        upstream of a node that shows other frames of its inputs than it makes
        (``NodeType.input_frames``: a hold), the frames it needs them to hold; a node
        reached along several paths gets them all, None (the whole shot) above all."""
        g = self.graph
        if not any(n.type.input_frames is not None for n in g.nodes.values()):
            return {}
        if self._topo[0] != g.revision:
            self._topo = (g.revision, g.topological_order())
        need: dict[str, set[int] | None] = {nid: set(self._frames) for nid in targets}
        for nid in reversed(self._topo[1]):
            if nid not in need:
                continue
            frames = need[nid]
            nt = g.nodes[nid].type
            if frames is not None and nt.input_frames is not None:
                try:
                    shown = nt.input_frames(nt.instantiate(), dict(g.nodes[nid].params), tuple(sorted(frames)))
                    frames = None if shown is None else {int(t) for t in shown if int(t) >= 0}
                except Exception as e:  # a node pack's bug: slower (its inputs whole), never wrong
                    self._emit(
                        "node_warning",
                        node=nid,
                        message=f"input_frames failed ({type(e).__name__}: {e}); its inputs are made for the whole shot",
                    )
                    frames = None
            for e in g.input_edges(nid):
                if e.src not in need:
                    need[e.src] = None if frames is None else set(frames)
                elif need[e.src] is not None:
                    need[e.src] = None if frames is None else need[e.src] | frames
        return {nid: None if fr is None else tuple(sorted(fr)) for nid, fr in need.items()}

    # evaluation ------------------------------------------------------------------------
    def evaluate(self, targets: list[str] | None = None, frames=None) -> EvalResult:
        """Evaluate ``targets`` ("node" or "node.port"; default: every sink), for the
        shot frames ``frames`` (None: the whole shot; else frame numbers from 0, any
        iterable or a ``run --frames`` string). Never raises for a node's failure (see
        ``EvalResult.errors``); raises Cancelled if cancelled."""
        from .frame_set import normalize_frames

        g = self.graph
        self._frames = normalize_frames(frames)
        self.cancel_event.clear()
        wanted: list[tuple[str, str | None]] = []
        for t in targets if targets is not None else g.sinks():
            nid, _, port = t.partition(".")
            if nid not in g.nodes:
                raise GraphError(f"no node {nid!r}")
            if port and port not in g.nodes[nid].type.outputs:
                raise GraphError(f"{g.nodes[nid].type_id} has no output {port!r}", node=nid, field=port)
            wanted.append((nid, port or None))
        self._refresh_fingerprints()
        self._node_frames = self._frames_per_node([nid for nid, _ in wanted]) if self._frames is not None else {}

        outputs: dict[str, dict[str, Any]] = {}
        stats: dict[str, NodeStats] = {}
        errors: dict[str, str] = {}
        # The walk: upstream from the targets until a cached value, in post-order, so
        # that the nodes to compute come out in an order that computes each after its
        # inputs. Nothing is computed yet: the walk only looks things up.
        order: list[str] = []  # every node met, in the walk's order (the report's order)
        plan: dict[str, str] = {}  # node -> its key, the nodes to compute, in order
        stack = [nid for nid, _ in reversed(wanted)]
        expanded: set[str] = set()
        while stack:
            nid = stack[-1]
            if nid in outputs or nid in plan:
                stack.pop()
                continue
            key = self._frame_key(nid)
            if nid not in expanded:
                hit = self._lookup(nid, key)
                if hit is not None:
                    outputs[nid], stats[nid] = hit
                    order.append(nid)
                    stack.pop()
                    continue
                expanded.add(nid)
                ups = [e.src for e in g.input_edges(nid) if e.src not in outputs and e.src not in plan]
                if ups:
                    stack.extend(ups)
                    continue
            stack.pop()
            plan[nid] = key
            order.append(nid)

        kept = self._warnings_upstream_of_hits(order, plan)
        self._preload(plan)
        ups = (
            {nid: [e.src for e in g.input_edges(nid) if e.src in plan] for nid in plan} if self.node_threads > 1 else {}
        )
        if ups and self._has_branches(ups):
            self._run_concurrently(plan, ups, outputs, stats, errors)
        else:
            for nid, key in plan.items():
                self._run_planned(nid, key, outputs, stats, errors)
        stats = {nid: stats[nid] for nid in order}  # the same order however the computes overlapped

        values = {}
        for nid, port in wanted:
            if nid in outputs:
                for p in [port] if port else list(g.nodes[nid].type.outputs):
                    values[(nid, p)] = outputs[nid][p]
        return EvalResult(
            values=values, stats=stats, errors=errors, outputs=outputs, frames=self._frames, kept_warnings=kept
        )

    # running the plan ------------------------------------------------------------------
    def _preload(self, plan: dict[str, str]) -> None:
        """Import what the planned nodes declare (``NodeType.imports``) here, before any
        of them computes; a module that does not import is left for its node's compute
        to report."""
        import importlib
        import sys

        g = self.graph
        for name in dict.fromkeys(m for nid in plan for m in g.nodes[nid].type.imports):
            if name not in sys.modules:
                try:
                    importlib.import_module(name)
                except Exception:  # noqa: BLE001 - the compute's own import names the failure
                    pass

    def _inputs_or_refusal(self, nid: str, outputs: dict, stats: dict, errors: dict):
        """The node's input values, or None after recording why it cannot run (a node
        upstream failed, a required input is not connected)."""
        g = self.graph
        n = g.nodes[nid]
        failed_up = sorted({e.src for e in g.input_edges(nid) if e.src in errors})
        missing = [
            p
            for p, s in n.type.inputs.items()
            if not s.optional and g.input_edge(nid, p) is None and (nid, p) not in self.feeds
        ]
        if failed_up or missing:
            st = NodeStats(nid, n.type_id)
            if failed_up:
                st.error = f"not computed: upstream node {failed_up[0]!r} failed"
                st.status = NodeStatus.BLOCKED
            else:
                st.error = f"required input {missing[0]!r} is not connected"
                st.status = NodeStatus.INCOMPLETE
            errors[nid] = st.error
            stats[nid] = st
            self._emit("node_failed", node=nid, stats=st)
            return None
        inputs = {}
        for p in n.type.inputs:
            e = g.input_edge(nid, p)
            inputs[p] = outputs[e.src][e.src_port] if e is not None else self.feeds.get((nid, p))
        return inputs

    @staticmethod
    def _has_branches(ups: dict[str, list[str]]) -> bool:
        """Whether two planned nodes could ever be ready at once (``ups``: each planned
        node's planned inputs): some planned node feeds two, or two have no planned
        input. A chain runs one node at a time, without the scheduler."""
        roots = 0
        fed: set[str] = set()
        for inputs in ups.values():
            if not inputs:
                roots += 1
                if roots > 1:
                    return True
            for u in set(inputs):
                if u in fed:
                    return True
                fed.add(u)
        return False

    def _run_planned(self, nid: str, key: str, outputs: dict, stats: dict, errors: dict) -> None:
        inputs = self._inputs_or_refusal(nid, outputs, stats, errors)
        if inputs is None:
            return
        st = NodeStats(nid, self.graph.nodes[nid].type_id)
        result = self._compute(nid, key, inputs, st)
        stats[nid] = st
        if result is None:
            errors[nid] = st.error
        else:
            outputs[nid] = result

    def _run_concurrently(
        self, plan: dict[str, str], ups: dict[str, list[str]], outputs: dict, stats: dict, errors: dict
    ) -> None:
        """Compute the planned nodes with up to ``node_threads`` at a time, as Gaffer
        and Houdini cook independent branches at once: the exports of a shot encode
        while another branch still runs. Most nodes spend their time in code that lets
        go of the GIL (numpy, the GL rasteriser, x264, zlib), so the threads share the
        cores.

        This thread computes the plan in its order, as one thread alone would. The
        helpers take a node only beside one that has run ``BESIDE_AFTER_S``: the ready
        node not yet taken at the head of the longest chain still to compute (that
        chain gates the run). A node of milliseconds is done before a helper would have
        helped, and two threads of small Python nodes only pass the GIL back and forth,
        so a plan of small nodes costs what it costs on one thread. This thread skips
        what a helper took and waits only for an input a helper is still making. The
        outputs are those of one node at a time, bit for bit: a node sees finished
        inputs, whatever ran beside it.

        A failure blocks only what depends on it, as one at a time; a cancellation (or
        an engine error, or Ctrl-C) stops the nodes in flight at their next check, waits
        for them, then is raised here."""
        from concurrent.futures import ThreadPoolExecutor

        order = list(plan)
        claimed: dict[str, int] = {}  # node -> the worker that took it (setdefault: one wins)
        finished: set[str] = set()
        since: dict[int, float] = {}  # worker -> when the node it computes started
        chain: dict[str, int] = {}  # the longest chain from each node, made at the first take
        cond = threading.Condition(threading.Lock())
        state = {"failure": None, "taken": 0}

        def fail(e: BaseException) -> None:
            """Cancelled, an engine error, Ctrl-C: the first is raised; no node starts after it."""
            with cond:
                if state["failure"] is None:
                    state["failure"] = e
                    self.cancel_event.set()  # the nodes in flight stop at their next check
                cond.notify_all()

        def run(nid: str, me: int) -> None:
            since[me] = time.perf_counter()
            try:
                self._run_planned(nid, plan[nid], outputs, stats, errors)
            except BaseException as e:
                fail(e)
                raise
            finally:
                since.pop(me, None)
            if me == 0:
                finished.add(nid)  # helpers look with a timeout: no one to wake
            else:
                with cond:
                    finished.add(nid)
                    cond.notify_all()  # this thread may be waiting for it

        def longest_chains() -> None:
            below: dict[str, list[str]] = {nid: [] for nid in order}
            for nid in order:
                for u in ups[nid]:
                    below[u].append(nid)
            for nid in reversed(order):  # dependents come later in the plan
                chain[nid] = 1 + max((chain[d] for d in below[nid]), default=0)

        def pick() -> str | None:
            """The ready node no one took with the longest chain below it."""
            if not chain:
                longest_chains()
            best = None
            for nid in order:
                if nid not in claimed and all(u in finished for u in ups[nid]):
                    if best is None or chain[nid] > chain[best]:
                        best = nid
            return best

        def help_out(me: int) -> None:
            wait = BESIDE_AFTER_S
            while True:
                with cond:
                    if state["failure"] is not None or len(claimed) == len(order):
                        return
                    cond.wait(wait)
                    if state["failure"] is not None:
                        return
                now = time.perf_counter()
                if not any(now - t >= BESIDE_AFTER_S for t in list(since.values())):
                    # young nodes, or none running: look again later, and less often
                    # while that goes on (each look costs the busy thread the GIL)
                    wait = min(2.0 * wait, 4 * BESIDE_AFTER_S)
                    continue
                nid = pick()
                if nid is None or claimed.setdefault(nid, me) != me:
                    continue
                state["taken"] += 1
                wait = BESIDE_AFTER_S
                run(nid, me)

        with ThreadPoolExecutor(max_workers=self.node_threads - 1, thread_name_prefix="hairgraph-node") as pool:
            helpers = [pool.submit(help_out, i) for i in range(1, self.node_threads)]
            try:
                for nid in order:
                    if state["failure"] is not None:
                        break
                    if claimed.setdefault(nid, 0) != 0:
                        continue  # a helper took it
                    while state["taken"] and not all(u in finished for u in ups[nid]):
                        # an input a helper is still making: something else meanwhile
                        other = pick()
                        if other is not None and claimed.setdefault(other, 0) == 0:
                            run(other, 0)
                            continue
                        with cond:  # until a helper finishes a node
                            if state["failure"] is None and not all(u in finished for u in ups[nid]):
                                cond.wait(BESIDE_AFTER_S)
                        if state["failure"] is not None:
                            break
                    if state["failure"] is not None:
                        break
                    run(nid, 0)
                with cond:
                    cond.notify_all()  # every node is taken: the helpers stop looking
                for h in helpers:
                    h.result()
            except BaseException as e:  # a failure here, or Ctrl-C: stop the helpers too
                fail(e)
        if state["failure"] is not None:
            raise state["failure"]

    def _lookup(self, nid: str, key: str):
        n = self.graph.nodes[nid]
        if n.type.side_effect:
            return self._lookup_side_effect(nid, key)
        value = self.memory.get(key)
        if value is not None:  # the hot path of an unchanged re-evaluation: keep it bare
            st = NodeStats(nid, n.type.type_id, 0.0, NodeStatus.MEMORY)
            kept = self._warnings.get(key)
            if kept:
                self._give_back_warnings(nid, st, kept)
            return value, st
        t0 = time.perf_counter()
        source = "memory"
        if value is None and self.disk is not None and not n.type.frame_aware:
            value = self.disk.get(key)
            source = "disk"
            if value is not None:
                _freeze(value)
                self.memory.put(key, value)
        if value is None:
            return None
        st = NodeStats(nid, n.type_id, seconds=time.perf_counter() - t0, status=NodeStatus(source))
        self._give_back_warnings(nid, st, self._kept_warnings(key))
        self._emit("node_cached", node=nid, stats=st)
        return value, st

    def _lookup_side_effect(self, nid: str, key: str):
        """A side effect (an export) is done if the same inputs already wrote the same
        files into the same folder and every one of them is still there, unchanged (its
        size and mtime as written); otherwise it runs again."""
        t0 = time.perf_counter()
        record = self.memory.get(key)
        source = "memory"
        if record is None and self.disk is not None:
            record, source = self.disk.get(key), "disk"
        if not isinstance(record, dict) or "files" not in record:
            return None
        for path, size, mtime in record["files"]:
            try:
                stat = os.stat(path)
            except OSError:
                return None
            if stat.st_size != size or stat.st_mtime_ns != mtime:
                return None
        n = self.graph.nodes[nid]
        st = NodeStats(nid, n.type_id, seconds=time.perf_counter() - t0, status=NodeStatus(source))
        self._give_back_warnings(nid, st, self._kept_warnings(key))
        self._emit("node_cached", node=nid, stats=st)
        return record["outputs"], st

    def _compute(self, nid: str, key: str, inputs: dict, st: NodeStats):
        n = self.graph.nodes[nid]
        nt = n.type
        ctx = EvalContext(
            nid,
            base_dir=self.base_dir,
            out_dir=self.out_dir,
            cancel_event=self.cancel_event,
            on_progress=lambda node, f, msg: self._emit("node_progress", node=node, fraction=f, message=msg),
            on_warning=lambda node, msg: self._emit("node_warning", node=node, message=msg),
            executor=self.executor,
            disk=self.disk,
            write_behind=self.write_behind,
            node_key=key,
            frames=self._node_frames.get(nid, self._frames) if nt.frame_aware else None,
            requested_frames=self._frames if nt.frame_aware else None,
            memory=self.memory,
            piece_scope=f"{nt.type_id}@{nt.version}",
        )
        ctx.check_cancelled()
        self._emit("node_started", node=nid)
        kwargs = dict(inputs)
        kwargs.update(n.params)
        if nt.wants_context:
            kwargs["ctx"] = ctx
        self.compute_counts[nid] = self.compute_counts.get(nid, 0) + 1
        t0 = time.perf_counter()
        try:
            result = nt.instantiate().compute(**kwargs)
            if not isinstance(result, dict) or set(result) != set(nt.outputs):
                got = sorted(result) if isinstance(result, dict) else type(result).__name__
                raise HairgraphError(f"compute returned {got}, expected the outputs {sorted(nt.outputs)}")
        except Cancelled:
            raise
        except Exception as e:
            st.seconds = time.perf_counter() - t0
            st.error = _reason(e)
            st.status = NodeStatus.FAILED
            st.bad_input = isinstance(e, NodeInputError)
            st.warnings = ctx.warnings
            self._emit("node_failed", node=nid, stats=st)
            return None
        st.seconds = time.perf_counter() - t0
        st.warnings = ctx.warnings
        st.pieces = dict(ctx.pieces)
        self._keep_warnings(key, st.warnings)
        _freeze(result)
        if nt.side_effect:
            files = []
            for p in dict.fromkeys(ctx.written):
                try:
                    stat = os.stat(p)
                except OSError:
                    continue
                files.append([str(p), stat.st_size, stat.st_mtime_ns])
            self.memory.put(key, {"outputs": result, "files": files})
            if self.disk is not None:
                self._disk_put(key, {"outputs": result, "files": files})
        else:
            self.memory.put(key, result)
            if self.disk is not None and not nt.frame_aware:
                self._disk_put(key, result)
        self._emit("node_finished", node=nid, stats=st)
        return result

    def _disk_put(self, key: str, value) -> None:
        (self.disk.put_later if self.write_behind else self.disk.put)(key, value)

    # warnings kept with results ------------------------------------------------------
    MAX_KEPT_WARNINGS = 4096  # outputs whose warnings are kept in memory (a few strings each)

    @staticmethod
    def _warnings_key(key: str) -> str:
        return hashlib.sha256(f"{key}|warnings".encode()).hexdigest()

    def _keep_warnings(self, key: str, warnings: list[str]) -> None:
        """Keep a compute's warnings with its output (key ``key``), in memory and on the
        disk (on the disk even where the output itself is not: a frame-aware node's
        pieces are, and a later run that does not need the node still reports them)."""
        if warnings:
            self._remember_warnings(key, tuple(warnings))
            if self.disk is not None:
                self._disk_put(self._warnings_key(key), list(warnings))
        elif key in self._warnings:  # the common case, no warning, costs a lookup
            self._remember_warnings(key, ())

    def _remember_warnings(self, key: str, warnings: tuple[str, ...]) -> None:
        with self._warnings_lock:
            self._n_warned -= bool(self._warnings.pop(key, ()))
            self._warnings[key] = warnings
            self._n_warned += bool(warnings)
            while len(self._warnings) > self.MAX_KEPT_WARNINGS:
                self._n_warned -= bool(self._warnings.pop(next(iter(self._warnings))))

    def _kept_warnings(self, key: str) -> tuple[str, ...]:
        """The warnings kept with the output ``key`` (memory, then disk), () if none."""
        kept = self._warnings.get(key)
        if kept is None:
            kept = ()
            if self.disk is not None:
                value = self.disk.get(self._warnings_key(key))
                if isinstance(value, list) and all(isinstance(w, str) for w in value):
                    kept = tuple(value)
            self._remember_warnings(key, kept)  # () too: the disk is asked once per key
        return kept

    def _give_back_warnings(self, nid: str, st: NodeStats, warnings: tuple[str, ...]) -> None:
        st.warnings = list(warnings)
        self._say_kept(nid, warnings)

    def _say_kept(self, nid: str, warnings) -> None:
        for message in warnings:
            self._emit("node_warning", node=nid, message=message, cached=True)

    def _warnings_upstream_of_hits(self, order: list[str], plan: dict[str, str]) -> dict[str, list[str]]:
        """The kept warnings of the nodes upstream of this walk's cache hits that it did
        not visit (everything after them came from a cache), each given back once. The
        same hits as the last walk's give the same answer without looking again (an
        unchanged re-evaluation stays a lookup per output)."""
        if self.disk is None and not self._n_warned:  # no warning anywhere to give back
            return {}
        hits = [nid for nid in order if nid not in plan]
        if not hits:
            return {}
        g = self.graph
        memo = (g.revision, tuple(self._frame_key(nid) for nid in hits))
        if self._unvisited_warnings[0] != memo:
            visited = set(order)
            unvisited = set().union(*(g.upstream(nid) for nid in hits)) - visited
            kept = {nid: w for nid in unvisited if (w := self._kept_warnings(self._frame_key(nid)))}
            if len(kept) > 1:  # said in dataflow order
                kept = {nid: kept[nid] for nid in g.topological_order() if nid in kept}
            self._unvisited_warnings = (memo, kept)
        kept = self._unvisited_warnings[1]
        for nid, warnings in kept.items():
            self._say_kept(nid, warnings)
        return {nid: list(w) for nid, w in kept.items()}

    def pull(self, *refs: str, frames=None):
        """Values for "node.port" refs (for the shot ``frames``, as ``evaluate`` takes
        them); raises NodeFailed for the first failed one."""
        if not refs:
            raise GraphError("evaluate needs at least one 'node.port'")
        for r in refs:
            if "." not in r:
                raise GraphError(f"{r!r} must look like 'node.port'")
        res = self.evaluate(list(refs), frames=frames)
        out = []
        for r in refs:
            nid, port = r.split(".", 1)
            if (nid, port) not in res.values:
                failed = next(iter(res.failed_roots()), nid)
                raise NodeFailed(failed, res.errors.get(failed, "not computed"))
            out.append(res.values[(nid, port)])
        return out[0] if len(out) == 1 else tuple(out)


def _reason(e: Exception) -> str:
    msg = str(e) or type(e).__name__
    if isinstance(e, (HairgraphError, ValueError, FileNotFoundError, KeyError)):
        return msg
    # An unexpected exception is a bug in a node: keep where it happened, on one line.
    tb = traceback.extract_tb(e.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    return f"{type(e).__name__}: {msg}{where}"
