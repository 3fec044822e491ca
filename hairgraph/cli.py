"""The ``hairgraph`` command line: run, validate, nodes, locks, sketch-template, cache, editor, bench.

This module owns the contract of docs/CONTRACTS.md: exit code 0 on success; 2 for bad input
(an unreadable, invalid or unsafe file, a bad ``--set``), with one line on stderr naming
the file, the node and the field and never a traceback; 1 when a node failed while
computing, with its id and the reason. ``run`` writes ``DIR/report.json`` and shows
progress for long nodes on stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

from .errors import HairgraphError, InputError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as for any other bad input
        self.exit(EXIT_BAD_INPUT, f"hairgraph: {message} (see '{self.prog} --help')\n")


def _parse_set(expr: str):
    if "=" not in expr:
        raise InputError(f"--set {expr!r}: expected NODE.PARAM=VALUE")
    ref, raw = expr.split("=", 1)
    if "." not in ref:
        raise InputError(f"--set {expr!r}: expected NODE.PARAM=VALUE")
    from .fileformat import parse_json_document

    try:
        value = parse_json_document(raw, "--set", max_bytes=1 << 20)
    except InputError:
        value = raw  # a bare word is a string: --set head.path=my_head.obj
    return ref, value


class ProgressPrinter:
    """Progress of long nodes on stderr: a rewritten line on a terminal, a line per
    10% otherwise (logs of farm jobs stay short)."""

    def __init__(self, stream=None, quiet: bool = False):
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.quiet = quiet
        self._last: dict[str, float] = {}
        self._lock = threading.Lock()  # nodes computing at once report from their threads

    def __call__(self, event: str, info: dict) -> None:
        if self.quiet:
            return
        with self._lock:
            self._report(event, info)

    def _report(self, event: str, info: dict) -> None:
        nid = info.get("node")
        if event == "node_progress":
            f = info["fraction"]
            last = self._last.get(nid, -1.0)
            if not self.tty and f - last < 0.1 and f < 1.0:
                return
            self._last[nid] = f
            bar = "#" * int(f * 24)
            line = f"[{nid}] {bar:<24} {f * 100:5.1f}% {info.get('message', '')}"
            if self.tty:
                self.stream.write("\r" + line[:110].ljust(110))
            else:
                self.stream.write(line + "\n")
            self.stream.flush()
        elif event in ("node_finished", "node_failed") and nid in self._last:
            st = info["stats"]
            end = "failed" if st.error else f"done in {st.seconds:.2f} s"
            self.stream.write(("\r" if self.tty else "") + f"[{nid}] {end}".ljust(110 if self.tty else 0) + "\n")
            self._last.pop(nid, None)
        elif event == "node_warning":
            # a warning kept with a cached result: said again, as the result still holds it
            kept = " (kept with its cached result)" if info.get("cached") else ""
            self.stream.write(f"hairgraph: warning: node {nid!r}{kept}: {info['message']}\n")


def cmd_run(args) -> int:
    from .evaluate import Evaluator
    from .frame_set import parse_frames
    from .report import run_report, write_report

    g = _load_with_sets(args)
    frames = parse_frames(args.frames) if args.frames is not None else None
    # every option checked before anything is made (the output folder, a Dask cluster)
    if args.workers is not None and args.workers < 1:
        raise InputError("--workers must be at least 1")
    if args.node_threads is not None and args.node_threads < 1:
        raise InputError("--node-threads must be at least 1")
    disk = _disk_cache(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError("--out names a file, not a folder", file=str(out))
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create the output folder: {e.strerror or e}", file=str(out)) from None
    if disk is not None:
        disk.sweep_temporaries()  # what a run killed mid-write left: never read, only clutter
    executor = None
    if args.scheduler or args.workers is not None:
        from .distributed import DaskExecutor

        executor = DaskExecutor(address=args.scheduler, n_workers=args.workers)
        if not args.quiet:
            sys.stderr.write(f"hairgraph: running chunks on {executor.describe()}\n")
    # write-behind: storing a result in the cache overlaps the nodes after it
    ev = Evaluator(g, disk=disk, out_dir=out, executor=executor, node_threads=args.node_threads, write_behind=True)
    ev.subscribe(ProgressPrinter(quiet=args.quiet))
    t0 = time.perf_counter()
    try:
        res = ev.evaluate(frames=frames)
    finally:
        if executor is not None:
            executor.close()
        if disk is not None:
            disk.flush()  # every result stored before the run reports (and prunes)
            if disk.write_errors:
                sys.stderr.write(
                    f"hairgraph: warning: {disk.write_errors} results could not be stored in the cache "
                    f"{disk.root} (a full disk? no write permission?): the next run computes them again\n"
                )
        if disk is not None and (disk.written or executor is not None):
            disk.prune()  # one scan: under the limit whatever other runs (or workers) wrote meanwhile
    wall = time.perf_counter() - t0
    report = run_report(ev, g, res, graph_file=args.file, seconds=wall)
    write_report(out, report)
    if args.json:
        print(json.dumps(report, indent=2))
    computed = sum(1 for s in res.stats.values() if s.cached is None and not s.error)
    cached = sum(1 for s in res.stats.values() if s.cached)
    roots = res.failed_roots()
    if roots:  # an error is one line, whatever else went right: the rest is in report.json
        more = f" ({len(roots) - 1} more failed: see {out / 'report.json'})" if len(roots) > 1 else ""
        reason = " ".join(res.errors[roots[0]].splitlines())
        sys.stderr.write(f"hairgraph: node {roots[0]!r} failed: {reason}{more}\n")
    elif not args.quiet:
        # the warnings said above scroll away in a farm's log: the summary counts them
        n_warn = sum(len(s.warnings) for s in res.stats.values()) + sum(map(len, res.kept_warnings.values()))
        warned = f"{n_warn} warning{'s' * (n_warn != 1)}; " if n_warn else ""
        sys.stderr.write(
            f"hairgraph: {len(res.stats)} nodes ({computed} computed, {cached} from cache) in {wall:.2f} s; "
            f"{warned}report: {out / 'report.json'}\n"
        )
    if res.errors:
        # A node that refused its input (a broken sketch file, an empty mesh, a NaN) is bad
        # input, exit 2, like a broken graph file; anything else is a failure, exit 1.
        if roots and all(res.stats[nid].bad_input for nid in roots):
            return EXIT_BAD_INPUT
        return EXIT_FAILED
    return EXIT_OK


def cmd_validate(args) -> int:
    from .fileformat import check_input_files, load

    g = load(args.file)
    g.validate()
    check_input_files(g)
    print(f"{args.file}: ok ({len(g.nodes)} nodes, {len(g.edges)} edges)")
    return EXIT_OK


def cmd_nodes(args) -> int:
    from .catalog import default_registry

    reg = default_registry()
    types = [t.describe() for t in reg.types()]
    if args.json:
        print(json.dumps({"nodes": types, "problems": reg.load_problems}, indent=2))
    else:
        print("\n\n".join("\n".join(_describe_text(t)) for t in types))
        for p in reg.load_problems:
            sys.stderr.write(f"hairgraph: warning: {p}\n")
    return EXIT_OK


def _describe_text(t: dict, width: int = 88) -> list[str]:
    """A node type as ``hairgraph nodes`` shows it: its doc wrapped at word boundaries,
    then one line per port and per parameter (default, range or choices, unit, doc)."""
    import textwrap

    def wrapped(text: str, indent: str) -> list[str]:
        return textwrap.wrap(
            text, width, initial_indent=indent, subsequent_indent=indent + "    ", break_long_words=False
        ) or [indent]

    lines = [f"{t['type']}  v{t['version']}  [{t['category']}]{'  (side effect)' if t['side_effect'] else ''}"]
    if t["doc"]:
        lines += wrapped(t["doc"], "  ")
    for p in t["inputs"]:
        opt = " (optional)" if p["optional"] else ""
        lines += wrapped(f"in     {p['name']}: {p['type']}{opt}" + (f" - {p['doc']}" if p["doc"] else ""), "  ")
    for p in t["outputs"]:
        lines += wrapped(f"out    {p['name']}: {p['type']}" + (f" - {p['doc']}" if p["doc"] else ""), "  ")
    for p in t["params"]:
        text = f"param  {p['name']} = " + ("<required>" if p["default"] is None else json.dumps(p["default"]))
        if "choices" in p:
            text += " {" + ", ".join(json.dumps(c) for c in p["choices"]) + "}"
        elif "min" in p or "max" in p:
            text += f" [{p.get('min', '-inf')}, {p.get('max', 'inf')}]"
        if p.get("unit"):
            text += f" {p['unit']}"
        if p["doc"]:
            text += f" - {p['doc']}"
        lines += wrapped(text, "  ")
    return lines


def _load_with_sets(args):
    """The graph file with its ``--set`` overrides applied, validated."""
    from .fileformat import load

    g = load(args.file)
    for expr in args.set or []:
        ref, value = _parse_set(expr)
        try:
            g.set(ref, value)
        except InputError as e:
            raise InputError(f"--set {expr!r}: {e}") from None
    g.validate()
    return g


def _disk_cache(args):
    from .cache import DiskCache

    return None if args.no_cache else DiskCache(args.cache)


def cmd_locks(args) -> int:
    from .sketch_template import format_locks, graph_locks

    g = _load_with_sets(args)
    rows = graph_locks(g, disk=_disk_cache(args))
    if args.json:
        several = len({r["node"] for r in rows}) > 1
        locks = [{"id": r["id"], "group": r["group"], **({"node": r["node"]} if several else {})} for r in rows]
        print(json.dumps({"locks": locks}, indent=2))
    else:
        print(format_locks(rows))
    return EXIT_OK


def cmd_sketch_template(args) -> int:
    from .sketch_template import write_sketch_template

    if args.frame < 0:
        raise InputError(f"--frame {args.frame} must be a shot frame number (0 or more)")
    g = _load_with_sets(args)
    t = write_sketch_template(g, args.frame, args.out, width=args.width, height=args.height, disk=_disk_cache(args))
    if not args.quiet:
        bg = "" if t.background is not None else " (no render.toon node: no background)"
        sys.stderr.write(
            f"hairgraph: wrote {args.out}: frame {t.frame}, {len(t.lock_ids)} locks, {t.width}x{t.height}{bg}\n"
        )
    return EXIT_OK


def _cache_size(args) -> int | None:
    """``--cache-size`` in bytes (None: ``HAIRGRAPH_CACHE_SIZE`` or the default)."""
    from .cache import parse_size

    raw = getattr(args, "cache_size", None)
    if raw is None:
        return None
    try:
        return parse_size(raw)
    except ValueError as e:
        raise InputError(f"--cache-size: {e}") from None


def _disk_cache(args):
    """The disk cache ``--cache``/``--no-cache``/``--cache-size`` ask for (None: none)."""
    from .cache import DiskCache

    if getattr(args, "no_cache", False):
        return None
    disk = DiskCache(args.cache, limit_bytes=_cache_size(args))
    if disk.root.exists() and not disk.root.is_dir():
        raise InputError("--cache names a file, not a folder", file=str(disk.root))
    return disk


def _add_disk_cache_options(p, what: str) -> None:
    c = p.add_mutually_exclusive_group()
    c.add_argument("--cache", metavar="DIR", default=None, help="disk cache folder (default: the user cache dir)")
    c.add_argument("--no-cache", action="store_true", help=f"use no disk cache ({what})")
    p.add_argument(
        "--cache-size",
        metavar="SIZE",
        default=None,
        help="disk cache limit, e.g. 500MB, 2GB, or bytes (default: $HAIRGRAPH_CACHE_SIZE or 4GiB)",
    )


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n < 10**9 else f"{n / 1e9:.2f} GB"


def cmd_cache(args) -> int:
    disk = _disk_cache(args)
    if args.action == "info":
        info = disk.info()
        if args.json:
            print(json.dumps(info, indent=2))
        else:
            print(f"{info['folder']}: {info['entries']} entries, {_mb(info['bytes'])} of a {_mb(info['limit'])} limit")
        return EXIT_OK
    removed, freed = disk.clear() if args.action == "clear" else disk.prune()
    info = disk.info()
    print(
        f"{info['folder']}: removed {removed} entries ({_mb(freed)}); "
        f"{info['entries']} left, {_mb(info['bytes'])} of a {_mb(info['limit'])} limit"
    )
    return EXIT_OK


def cmd_editor(args) -> int:
    try:
        from .editor import main as editor_main  # noqa: F401
    except ImportError:
        raise InputError(
            "the node editor is not part of this version (it needs PySide6 and hairgraph.editor)"
        ) from None
    disk = _disk_cache(args)
    if disk is not None:
        try:  # said once here, rather than each result failing to be stored unseen
            disk.root.mkdir(parents=True, exist_ok=True)
            if not os.access(disk.root, os.W_OK):
                raise PermissionError("no write permission")
        except OSError as e:
            sys.stderr.write(
                f"hairgraph: warning: the disk cache {disk.root} cannot be written ({e.strerror or e}): "
                "the editor keeps its results in memory only\n"
            )
            disk = None
    if disk is not None:
        disk.sweep_temporaries()
    args.disk_cache = disk
    return editor_main(args)


def cmd_bench(args) -> int:
    from . import bench

    for flag in ("repeats", "chains", "designs"):  # 0 or less: nothing to measure
        value = getattr(args, flag, None)
        if value is not None and value < 1:
            raise InputError(f"--{flag}: {value} must be at least 1")
    result = bench.run(args.name, repeats=args.repeats, options=vars(args))
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(bench.format_text(result))
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="hairgraph", description="Simulation-based cartoon hair animation as node graphs.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("run", help="evaluate a .hgraph file headless")
    r.add_argument("file")
    r.add_argument("--out", default="out", help="folder for everything the graph writes and report.json")
    r.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE", help="override a parameter (JSON value)")
    r.add_argument(
        "--frames",
        metavar="LIST",
        default=None,
        help="render and write only these shot frames, counted from 0 like key frames: 10-19, 0,12,24, 0-119:2",
    )
    _add_disk_cache_options(r, "compute everything")
    s = r.add_mutually_exclusive_group()
    s.add_argument("--scheduler", metavar="ADDRESS", help="run chunks of work on this Dask scheduler (tcp://host:8786)")
    s.add_argument("--workers", type=int, metavar="N", help="run chunks of work on a local Dask cluster of N workers")
    r.add_argument(
        "--node-threads",
        type=int,
        metavar="N",
        default=None,
        help="nodes computed at once, independent branches side by side (default: $HAIRGRAPH_NODE_THREADS or 2)",
    )
    r.add_argument("--json", action="store_true", help="print the report as JSON on stdout")
    r.add_argument("--quiet", action="store_true", help="no progress on stderr")
    r.set_defaults(fn=cmd_run)

    v = sub.add_parser("validate", help="parse, schema-check and type-check a .hgraph file")
    v.add_argument("file")
    v.set_defaults(fn=cmd_validate)

    n = sub.add_parser("nodes", help="list the registered node types")
    n.add_argument("--json", action="store_true")
    n.set_defaults(fn=cmd_nodes)

    def graph_options(q):
        q.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE", help="override a parameter (JSON value)")
        c = q.add_mutually_exclusive_group()
        c.add_argument("--cache", metavar="DIR", default=None, help="disk cache folder (default: the user cache dir)")
        c.add_argument("--no-cache", action="store_true", help="use no disk cache")

    lk = sub.add_parser("locks", help="the lock ids and groups of a graph's hair model (for sketch files)")
    lk.add_argument("file")
    lk.add_argument("--json", action="store_true", help='{"locks": [{"id", "group"}]} on stdout')
    graph_options(lk)
    lk.set_defaults(fn=cmd_locks)

    st = sub.add_parser("sketch-template", help="a frame of a graph as an SVG to draw a key sketch over")
    st.add_argument("file")
    st.add_argument("--frame", type=int, required=True, metavar="N", help="the shot frame (0-based)")
    st.add_argument("--out", required=True, metavar="FILE.svg", help="the SVG to write")
    st.add_argument("--width", type=int, default=None, metavar="W", help="pixels (default: the camera's)")
    st.add_argument("--height", type=int, default=None, metavar="H", help="pixels (default: the camera's)")
    st.add_argument("--quiet", action="store_true", help="no summary line on stderr")
    graph_options(st)
    st.set_defaults(fn=cmd_sketch_template)

    ca = sub.add_parser("cache", help="the disk cache: info, prune (to its limit), clear")
    cas = ca.add_subparsers(dest="action", required=True, parser_class=_Parser)
    cache_dir = {"metavar": "DIR", "default": None, "help": "disk cache folder (default: the user cache dir)"}
    ci = cas.add_parser("info", help="entries, total bytes, the limit, the folder")
    ci.add_argument("--cache", **cache_dir)
    ci.add_argument("--cache-size", metavar="SIZE", default=None, help="the limit to show (default: as for run)")
    ci.add_argument("--json", action="store_true", help='{"folder", "entries", "bytes", "limit"} on stdout')
    cp = cas.add_parser("prune", help="evict least recently used entries down to the limit")
    cp.add_argument("--cache", **cache_dir)
    cp.add_argument("--cache-size", metavar="SIZE", default=None, help="the limit (default: as for run)")
    cc = cas.add_parser("clear", help="remove every entry")
    cc.add_argument("--cache", **cache_dir)
    ca.set_defaults(fn=cmd_cache)

    e = sub.add_parser("editor", help="the Qt node editor")
    e.add_argument("file", nargs="?")
    e.add_argument("--screenshot", metavar="PNG")
    # the same cache as run's: a shot run at a shell opens with its results, and back
    _add_disk_cache_options(e, "keep results in memory only")
    e.set_defaults(fn=cmd_editor)

    b = sub.add_parser("bench", help="benchmarks, each against its peer in the same run")
    b.add_argument("name", nargs="?", default="engine", choices=("engine", "sim", "pipeline", "editor"))
    b.add_argument("--json", action="store_true")
    b.add_argument("--repeats", type=int, default=None)
    b.add_argument("--save", metavar="FILE.npy", default=None)
    b.add_argument("--chains", type=int, default=None, help="sim: chains in the batch (default: HC16's 8192)")
    b.add_argument(
        "--designs",
        type=int,
        default=None,
        help="sim: build a database of N designs in-process and on 1 and 2 Dask workers",
    )
    b.set_defaults(fn=cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.fn(args)
    except InputError as e:
        sys.stderr.write(f"hairgraph: {e}\n")
        return EXIT_BAD_INPUT
    except HairgraphError as e:
        sys.stderr.write(f"hairgraph: {e}\n")
        return EXIT_FAILED
    except KeyboardInterrupt:
        sys.stderr.write("hairgraph: interrupted\n")
        return 130
    except BrokenPipeError:
        os._exit(EXIT_OK)


if __name__ == "__main__":
    sys.exit(main())
