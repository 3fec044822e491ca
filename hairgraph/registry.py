"""The registry of node types: who can be instantiated in a graph, found by type id.

This module owns the table from type id to ``NodeType``. Node packs (the built-in
``hairgraph_nodes`` included) register through the ``hairgraph.nodes`` entry-point
group; presets add their node types and parameter presets on top. A loaded file only
ever *looks up* ids here: it never imports a module it names.
"""

from __future__ import annotations

import os
import re
from importlib.metadata import entry_points

from .errors import InputError
from .schema import NODE_ATTR, TYPE_ID_RE, NodeType

ENTRY_POINT_GROUP = "hairgraph.nodes"


class Registry:
    """Node types by id, plus parameter presets by node type."""

    def __init__(self, types: dict[str, NodeType] | None = None):
        self._types: dict[str, NodeType] = dict(types or {})
        self.param_presets: dict[str, dict[str, dict]] = {}
        self.load_problems: list[str] = []

    # registration ----------------------------------------------------------------
    def register(self, obj, *, source: str | None = None, replace: bool = False) -> NodeType:
        nt = obj if isinstance(obj, NodeType) else getattr(obj, NODE_ATTR, None)
        if nt is None:
            raise TypeError(f"{obj!r} is not a node class (decorate it with @node)")
        if not TYPE_ID_RE.match(nt.type_id):
            raise ValueError(f"bad node type id {nt.type_id!r}")
        if nt.type_id in self._types and not replace and self._types[nt.type_id].cls is not nt.cls:
            raise ValueError(f"node type {nt.type_id!r} is registered twice")
        if source:
            nt.source = source
        self._types[nt.type_id] = nt
        return nt

    def load_entry_points(self, group: str = ENTRY_POINT_GROUP) -> None:
        """Register every node pack installed under the entry-point group. A broken
        third-party pack is reported in ``load_problems``, not fatal."""
        for ep in sorted(entry_points(group=group), key=lambda e: (e.name != "builtin", e.name)):
            try:
                obj = ep.load()
                classes = obj() if callable(obj) and not isinstance(obj, type) else obj
                if isinstance(classes, type):
                    classes = [classes]
                for cls in classes:
                    self.register(cls, source=ep.name)
            except Exception as e:  # a pack's own bug must not take the runner down
                self.load_problems.append(f"node pack {ep.name!r}: {type(e).__name__}: {e}")

    def load_env_packs(self, spec: str | None = None) -> None:
        """Node packs named in ``$HAIRGRAPH_NODE_PACKS`` ("module:function" or "module"
        entries, separated by "," or ";", not by os.pathsep: ":" is taken by the entries
        themselves): for developing a pack without installing it. This names modules
        through the environment of the user's own shell, never through a file."""
        spec = os.environ.get("HAIRGRAPH_NODE_PACKS", "") if spec is None else spec
        import importlib

        for item in filter(None, (s.strip() for s in re.split(r"[,;]", spec))):
            mod, _, attr = item.partition(":")
            try:
                obj = getattr(importlib.import_module(mod), attr or "node_classes")
                for cls in obj() if callable(obj) else obj:
                    self.register(cls, source=item)
            except Exception as e:
                self.load_problems.append(f"node pack {item!r}: {type(e).__name__}: {e}")

    def child(self) -> Registry:
        """A copy to add a graph's own presets to without touching the shared one."""
        r = Registry(self._types)
        r.param_presets = {k: dict(v) for k, v in self.param_presets.items()}
        r.load_problems = list(self.load_problems)
        return r

    # lookup ----------------------------------------------------------------------
    def get(self, type_id: str) -> NodeType:
        try:
            return self._types[type_id]
        except (KeyError, TypeError):
            raise InputError(f"unknown node type {str(type_id)[:80]!r}") from None

    def __contains__(self, type_id) -> bool:
        return type_id in self._types

    def types(self) -> list[NodeType]:
        return [self._types[k] for k in sorted(self._types)]
