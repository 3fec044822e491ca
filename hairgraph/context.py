"""The evaluation context a node's ``compute`` may ask for (a ``ctx`` argument).

It is the node's only window on the world outside its inputs and parameters:
progress reports, cooperative cancellation, warnings, input paths resolved relative to
the graph file, output paths confined to the run's ``--out`` folder, the shot frames the
evaluation asks for (``frames``, for frame-aware nodes) and a cache of per-frame pieces
(``lookup_piece``, ``store_piece``) so a frame computed once, for any request, is not computed again.
Nodes never print; they call ``ctx.progress``.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from pathlib import Path

from .errors import Cancelled, NodeInputError, ParamError
from .schema import check_relative_path

FINGERPRINT_HASH_LIMIT = 64 << 20


class EvalContext:
    """Per-node view of one evaluation."""

    def __init__(
        self,
        node_id: str,
        *,
        base_dir: Path | None = None,
        out_dir: Path | None = None,
        cancel_event: threading.Event | None = None,
        on_progress: Callable[[str, float, str], None] | None = None,
        on_warning: Callable[[str, str], None] | None = None,
        executor=None,
        disk=None,
        write_behind: bool = False,
        node_key: str = "",
        frames: tuple[int, ...] | None = None,
        requested_frames: tuple[int, ...] | None = None,
        memory=None,
        piece_scope: str = "",
    ):
        self.node_id = node_id
        self.base_dir = Path(base_dir) if base_dir else Path.cwd()
        self.out_dir = Path(out_dir) if out_dir else None
        self._cancel = cancel_event or threading.Event()
        self._on_progress = on_progress
        self._on_warning = on_warning
        self.warnings: list[str] = []
        self._executor = executor
        self._disk = disk
        self._write_behind = write_behind  # pieces stored by disk.put_later (see Evaluator)
        self.node_key = node_key
        # The shot frames asked for (sorted, distinct), or None for the whole shot.
        self.frames = frames
        # The evaluation's own request (``frames`` may hold more: a hold's earlier frames),
        # which a refusal names: the frames the user asked for, not those a node added.
        self.requested_frames = requested_frames if requested_frames is not None else frames
        self._memory = memory
        self._piece_scope = piece_scope  # the node type and version: pieces of one type only
        self.pieces = {"reused": 0, "computed": 0}
        self.written: list[Path] = []  # every output path handed out: a side effect's files

    # progress and cancellation -------------------------------------------------
    def progress(self, fraction: float, message: str = "") -> None:
        """Report progress in [0, 1]; also a cancellation point."""
        self.check_cancelled()
        if self._on_progress is not None:
            self._on_progress(self.node_id, min(max(float(fraction), 0.0), 1.0), message)

    def check_cancelled(self) -> None:
        if self._cancel.is_set():
            raise Cancelled(f"node {self.node_id!r}: cancelled")

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def warn(self, message: str) -> None:
        self.warnings.append(message)
        if self._on_warning is not None:
            self._on_warning(self.node_id, message)

    # chunked work -------------------------------------------------------------------
    @property
    def chunks_run_here(self) -> bool:
        """Whether ``map`` runs chunks in this process (no cluster): a chunk may then
        write straight into the node's own output arrays instead of returning a copy."""
        return self._executor is None or self._executor.name == "local"

    def map(
        self,
        fn: Callable,
        items,
        *,
        label: str = "chunks",
        message: str = "",
        on_result: Callable | None = None,
        local_pool=None,
    ) -> list:
        """``[fn(item) for item in items]``, run where the evaluation's executor says (here,
        or as tasks on a Dask cluster), with progress as chunks finish. ``fn`` must be a
        module-level function of plain data: each chunk gives the same bits anywhere.
        ``on_result(i, value)`` is called, on this thread and in chunk order, as each chunk
        finishes (keep its pieces at once: a cancelled evaluation then loses only the
        chunks in flight). ``local_pool``: a ``concurrent.futures.Executor`` the chunks
        run on, several at once, when they run in this process (None: one after another
        on this thread); a cluster ignores it."""
        from .distributed import LocalExecutor, chunk_keys

        items = list(items)
        executor = self._executor or LocalExecutor()
        keys = chunk_keys(self.node_key or self.node_id, label, len(items))
        done = [0]
        where = executor.describe()

        def on_done(i, n, value):
            if on_result is not None:
                on_result(i, value)
            done[0] += 1
            self.progress(done[0] / n, f"{message + ': ' if message else ''}{label} {done[0]}/{n} ({where})")

        # Locally the node's whole output is cached anyway; chunks are cached where they are
        # the unit of work that other machines and later runs can reuse.
        disk = self._disk if executor.name != "local" else None
        extra = {"pool": local_pool} if local_pool is not None and executor.name == "local" else {}
        return executor.map(fn, items, keys=keys, disk=disk, on_done=on_done, cancelled=lambda: self.cancelled, **extra)

    # frames ---------------------------------------------------------------------
    def shot_frames(self, n_frames: int):
        """(N,) int64, the frames of a shot of ``n_frames`` this evaluation asks for (all
        of them unless a frame range was asked for); a request past the shot's end is
        refused (NodeInputError, one line)."""
        from .frame_set import frames_in_shot

        return frames_in_shot(self.frames, n_frames, requested=self.requested_frames)

    def _piece_key(self, content_digest: str) -> str:
        import hashlib

        return hashlib.sha256(f"piece1|{self._piece_scope}|{content_digest}".encode()).hexdigest()

    def lookup_piece(self, content_digest: str):
        """A per-frame piece of this node's work (a drawing, a frame's meshes) that an
        earlier request made, from the evaluation's memory or disk cache, or None. The
        digest is the node's to compute from everything the piece depends on (its own
        inputs, not upstream keys), so a piece whose inputs did not change is reused
        whatever else changed in the shot."""
        key = self._piece_key(content_digest)
        for cache in (self._memory, self._disk):
            if cache is None:
                continue
            value = cache.get(key)
            if value is not None:
                if cache is self._disk and self._memory is not None:
                    self._memory.put(key, value)
                self.pieces["reused"] += 1
                return value
        return None

    def store_piece(self, content_digest: str, value, *, disk: bool = True) -> None:
        """Keep a piece made now (see ``lookup_piece``) in the memory and disk caches;
        ``disk=False`` keeps it in memory only, for pieces that are cheaper to make again
        than to store (an edit in the same session still finds them)."""
        key = self._piece_key(content_digest)
        self.pieces["computed"] += 1
        if self._memory is not None:
            self._memory.put(key, value)
        if disk and self._disk is not None:
            (self._disk.put_later if self._write_behind else self._disk.put)(key, value)

    # files ---------------------------------------------------------------------
    def resolve_input(self, path: str) -> Path:
        """An input file named by a parameter, relative to the graph file's folder."""
        if not path:
            raise NodeInputError("no file given")
        p = Path(os.path.expanduser(path))
        return p if p.is_absolute() else (self.base_dir / p)

    def file_fingerprint(self, path: str) -> dict:
        """Outside state of an input file for a node's ``fingerprint``: its size and mtime,
        and the SHA-256 of its content when it is under 64 MiB. The content, not the
        absolute path, so a moved file or another worker's copy reuses the cache."""
        try:
            p = self.resolve_input(path)
            st = p.stat()
        except (OSError, NodeInputError):
            return {"missing": str(path)}
        fp = {"size": st.st_size, "mtime_ns": st.st_mtime_ns}
        if st.st_size <= FINGERPRINT_HASH_LIMIT:
            import hashlib

            h = hashlib.sha256()
            try:
                with p.open("rb") as f:
                    for block in iter(lambda: f.read(1 << 20), b""):
                        h.update(block)
                fp["sha256"] = h.hexdigest()
            except OSError:
                pass
        return fp

    def output_path(self, relative: str) -> Path:
        """A path under the run's --out folder; anything else is refused."""
        if self.out_dir is None:
            raise NodeInputError("this evaluation has no output folder (--out)")
        try:
            check_relative_path(relative)
        except ParamError as e:
            raise NodeInputError(str(e)) from None
        target = (self.out_dir / relative).resolve()
        root = self.out_dir.resolve()
        if root != target and root not in target.parents:
            raise NodeInputError(f"path {relative!r} leaves the output folder")
        target.parent.mkdir(parents=True, exist_ok=True)
        self.written.append(target)
        return target
