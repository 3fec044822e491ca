"""Node declarations: ports, parameters and the ``@node`` decorator.

This module owns how a node *type* is described as data: its typed input and output
ports (``In``/``Out``), its parameters (``Param``: default, range or choices, unit, one
doc line) and the ``NodeType`` record the registry, the validator, the evaluator and
the editor all read. A node author writes a class with these declarations and a pure
``compute``; the engine derives cache keys, dirtiness and widgets from the declaration,
so the author never writes a hash by hand (Gaffer's ``hash()``/``affects()`` drift is
the bug this avoids).
"""

from __future__ import annotations

import inspect
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .errors import ParamError

TYPE_ID_RE = re.compile(r"^[a-z][a-z0-9_]*(\.[a-z][a-z0-9_]*)+$")

PARAM_KINDS = (
    "float",
    "int",
    "bool",
    "str",
    "choice",
    "vec",
    "color",
    "path",  # an input file, resolved relative to the graph file
    "paths",  # a list of input files, each resolved relative to the graph file
    "outpath",  # a file name written under the run's --out folder, never outside it
    "list",  # a JSON list of scalars / lists / small dicts (e.g. impulse designs)
    "json",  # any JSON value (dicts allowed), validated by the node itself
)


class _Missing:
    def __repr__(self) -> str:
        return "<required>"


MISSING = _Missing()


def _is_json_value(value: Any, depth: int = 0) -> bool:
    if depth > 32:
        return False
    if value is None or isinstance(value, (bool, str)):
        return True
    if isinstance(value, int):
        return True
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, list):
        return all(_is_json_value(v, depth + 1) for v in value)
    if isinstance(value, dict):
        return all(isinstance(k, str) and _is_json_value(v, depth + 1) for k, v in value.items())
    return False


@dataclass(frozen=True)
class Param:
    """A node parameter, declared as data.

    ``kind`` is inferred from ``default`` when not given: bool, int, float, str, and a
    list of numbers of length ``size`` is a ``vec``. ``min``/``max`` bound numbers and
    every component of a vec; ``choices`` makes it a ``choice``.
    """

    default: Any = MISSING
    min: float | None = None
    max: float | None = None
    choices: tuple | None = None
    unit: str = ""
    doc: str = ""
    kind: str | None = None
    scale: str = "linear"  # "linear" | "log": how an editor slider should move
    size: int | None = None  # vec/color length
    step: float | None = None
    name: str = ""  # filled in by @node

    def resolved_kind(self) -> str:
        if self.kind:
            return self.kind
        if self.choices is not None:
            return "choice"
        d = self.default
        if isinstance(d, bool):
            return "bool"
        if isinstance(d, int):
            return "int"
        if isinstance(d, float):
            return "float"
        if isinstance(d, str):
            return "str"
        if isinstance(d, (list, tuple)) and d and all(isinstance(v, (int, float)) for v in d):
            return "vec"
        if isinstance(d, (list, tuple)):
            return "list"
        return "json"

    def validate(self, value: Any) -> Any:
        """Return the canonical form of ``value`` or raise ``ParamError`` saying why."""
        kind = self.resolved_kind()
        if not _is_json_value(value):
            raise ParamError(f"expected a finite JSON value, got {_short(value)}")
        if kind == "bool":
            if not isinstance(value, bool):
                raise ParamError(f"expected true or false, got {_short(value)}")
            return value
        if kind in ("int", "float"):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParamError(f"expected a number, got {_short(value)}")
            if kind == "int":
                if isinstance(value, float):
                    if not value.is_integer():
                        raise ParamError(f"expected an integer, got {value!r}")
                    value = int(value)
            else:
                value = float(value)
            self._check_range(value)
            return value
        if kind == "choice":
            if value not in self.choices:
                raise ParamError(f"expected one of {list(self.choices)}, got {_short(value)}")
            return value
        if kind in ("vec", "color"):
            if not isinstance(value, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
            ):
                raise ParamError(f"expected a list of numbers, got {_short(value)}")
            size = self.size or (len(self.default) if isinstance(self.default, (list, tuple)) else None)
            if size is not None and len(value) != size:
                raise ParamError(f"expected {size} numbers, got {len(value)}")
            value = [float(v) for v in value]
            for v in value:
                self._check_range(v)
            return value
        if kind in ("str", "path", "outpath"):
            if not isinstance(value, str):
                raise ParamError(f"expected a string, got {_short(value)}")
            if len(value) > 4096:
                raise ParamError("string longer than 4096 characters")
            if kind == "outpath":
                check_relative_path(value)
            return value
        if kind == "paths":
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                raise ParamError(f"expected a list of file names, got {_short(value)}")
            return value
        if kind == "list":
            if not isinstance(value, list):
                raise ParamError(f"expected a list, got {_short(value)}")
            return value
        return value  # json: any finite JSON value, the node checks its structure

    def _check_range(self, v: float) -> None:
        if self.min is not None and v < self.min:
            raise ParamError(f"{v!r} is below the minimum {self.min!r}")
        if self.max is not None and v > self.max:
            raise ParamError(f"{v!r} is above the maximum {self.max!r}")

    def describe(self) -> dict:
        d = {
            "name": self.name,
            "kind": self.resolved_kind(),
            "default": None if self.default is MISSING else _jsonable(self.default),
            "doc": self.doc,
        }
        for k in ("min", "max", "unit", "step", "size"):
            v = getattr(self, k)
            if v not in (None, ""):
                d[k] = v
        if self.choices is not None:
            d["choices"] = list(self.choices)
        if self.scale != "linear":
            d["scale"] = self.scale
        return d


def check_relative_path(value: str) -> None:
    """Refuse a path that is absolute or climbs out of its folder with ``..``."""
    import posixpath

    if not value:
        raise ParamError("empty path")
    norm = value.replace("\\", "/")
    if norm.startswith("/") or re.match(r"^[A-Za-z]:", norm) or "\x00" in norm:
        raise ParamError(f"path {value!r} must be relative to the output folder")
    parts = posixpath.normpath(norm).split("/")
    if ".." in parts:
        raise ParamError(f"path {value!r} climbs out of the output folder")


def _short(value: Any) -> str:
    r = repr(value)
    return r if len(r) <= 60 else r[:57] + "..."


def _jsonable(v: Any) -> Any:
    if isinstance(v, tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, list):
        return [_jsonable(x) for x in v]
    return v


@dataclass(frozen=True)
class In:
    """An input port. ``type`` is a wire data class (or ``object`` for anything)."""

    type: type = object
    doc: str = ""
    optional: bool = False
    name: str = ""


@dataclass(frozen=True)
class Out:
    """An output port."""

    type: type = object
    doc: str = ""
    name: str = ""


def type_name(t: type) -> str:
    return "Any" if t is object else getattr(t, "__name__", str(t))


def types_compatible(src: type, dst: type) -> bool:
    if dst is object or src is object:
        return True
    try:
        return issubclass(src, dst)
    except TypeError:
        return False


@dataclass
class NodeType:
    """Everything the engine knows of a node type, read from its declaration."""

    type_id: str
    version: int
    cls: type
    category: str
    doc: str
    inputs: dict[str, In]
    outputs: dict[str, Out]
    params: dict[str, Param]
    wants_context: bool
    # Outside state: ``fingerprint(params, ctx) -> JSON`` (a file's size and mtime...)
    fingerprint: Callable[..., Any] | None = None
    # Side-effect nodes (exports) always run when pulled and are never disk-cached.
    side_effect: bool = False
    # Frame-aware nodes (per-frame work: poses, meshes, drawings, exported frames) compute only
    # the shot frames an evaluation asks for (``EvalContext.frames``); their cache key,
    # and that of everything downstream, then names the frames.
    frame_aware: bool = False
    # A node that shows other frames of its input than it makes (a hold, a time warp):
    # ``input_frames(params, frames) -> iterable of frames``, the shot frames its inputs
    # must hold for it to make ``frames`` (as Gaffer's TimeWarp changes the context its
    # inputs are computed in); None: the same frames. One that raises is a warning, and
    # its inputs are made for the whole shot.
    input_frames: Callable[..., Any] | None = None
    # Modules the compute imports that must be imported with no other node computing:
    # the evaluator imports them on its own thread before it starts any compute (pxr's
    # libraries let go of the GIL while they hold the dynamic loader's lock as they load,
    # so a node beside them that loads a library of its own never wakes up).
    imports: tuple[str, ...] = ()
    # {from_type_version: fn(params) -> params}: how older saved params are upgraded.
    migrations: dict[int, Callable[[dict], dict]] = field(default_factory=dict)
    source: str = "builtin"
    # A subgraph preset's node type: its document's digest, part of every cache key of its
    # nodes (editing the preset dirties them); "" for a type declared in code, whose version
    # says when its computation changed.
    content_hash: str = ""
    # The subgraph preset document (the parsed .hgpreset) the type was built from; None for
    # a type declared in code.
    preset_document: dict | None = None

    def describe(self) -> dict:
        return {
            "type": self.type_id,
            "version": self.version,
            "category": self.category,
            "doc": self.doc,
            "inputs": [
                {"name": p.name, "type": type_name(p.type), "optional": p.optional, "doc": p.doc}
                for p in self.inputs.values()
            ],
            "outputs": [{"name": p.name, "type": type_name(p.type), "doc": p.doc} for p in self.outputs.values()],
            "params": [p.describe() for p in self.params.values()],
            "side_effect": self.side_effect,
            "frame_aware": self.frame_aware,
            "source": self.source,
        }

    def default_params(self) -> dict:
        return {n: p.default for n, p in self.params.items() if p.default is not MISSING}

    def instantiate(self):
        return self.cls()


NODE_ATTR = "__hairgraph_node__"


def node(
    type_id: str,
    *,
    version: int = 1,
    category: str = "",
    side_effect: bool = False,
    frame_aware: bool = False,
    imports: tuple[str, ...] = (),
    migrations: dict[int, Callable[[dict], dict]] | None = None,
):
    """Class decorator: read the class's ``In``/``Out``/``Param`` attributes into a
    ``NodeType`` and attach it to the class. Registration happens when a registry
    loads the node pack, never as an import side effect on a global."""

    if not TYPE_ID_RE.match(type_id):
        raise ValueError(f"node type id {type_id!r} must look like 'family.name'")

    def wrap(cls):
        inputs: dict[str, In] = {}
        outputs: dict[str, Out] = {}
        params: dict[str, Param] = {}
        for klass in reversed(cls.__mro__):
            for attr, val in vars(klass).items():
                if isinstance(val, In):
                    inputs[attr] = In(val.type, val.doc, val.optional, attr)
                elif isinstance(val, Out):
                    outputs[attr] = Out(val.type, val.doc, attr)
                elif isinstance(val, Param):
                    params[attr] = Param(**{**val.__dict__, "name": attr})
        clash = set(inputs) & set(params)
        if clash:
            raise ValueError(f"{type_id}: {sorted(clash)} are both an input and a parameter")
        compute = getattr(cls, "compute", None)
        if compute is None:
            raise ValueError(f"{type_id}: a node needs a compute method")
        sig = inspect.signature(compute)
        wants_context = "ctx" in sig.parameters
        for p in params.values():
            if p.default is not MISSING:
                p.validate(_jsonable(p.default))  # a bad default is the author's bug: fail early
        fp = getattr(cls, "fingerprint", None)
        window = getattr(cls, "input_frames", None)
        doc = inspect.getdoc(cls) or ""
        nt = NodeType(
            type_id=type_id,
            version=version,
            cls=cls,
            category=category or type_id.split(".")[0].capitalize(),
            doc=doc.split("\n\n")[0].replace("\n", " "),
            inputs=inputs,
            outputs=outputs,
            params=params,
            wants_context=wants_context,
            fingerprint=fp,
            input_frames=window,
            side_effect=side_effect,
            frame_aware=frame_aware,
            imports=tuple(imports),
            migrations=dict(migrations or {}),
            source=cls.__module__,
        )
        setattr(cls, NODE_ATTR, nt)
        return cls

    return wrap
