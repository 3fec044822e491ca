"""The process's catalog of node types: the installed node packs plus the user's presets.

This module owns ``default_registry()``, the registry that the command line, the editor
and ``hairgraph.load`` / ``hairgraph.new`` use when given none, and where the user's
presets live (``user_preset_dirs``). Presets are added to a registry from here, above
both, so ``registry`` never imports ``presets`` (which itself builds on ``registry``).
"""

from __future__ import annotations

import os
from pathlib import Path

from .presets import load_presets_into
from .registry import Registry


def user_preset_dirs() -> list[Path]:
    """``$HAIRGRAPH_PRESET_PATH`` (os.pathsep separated) and the user's data folder."""
    dirs = [Path(p) for p in os.environ.get("HAIRGRAPH_PRESET_PATH", "").split(os.pathsep) if p]
    try:
        import platformdirs

        dirs.append(Path(platformdirs.user_data_dir("hairgraph")) / "presets")
    except ImportError:
        pass
    return dirs


_DEFAULT: Registry | None = None


def default_registry() -> Registry:
    """The installed node packs plus the user's presets, built once per process."""
    global _DEFAULT
    if _DEFAULT is None:
        r = Registry()
        r.load_entry_points()
        r.load_env_packs()
        for d in user_preset_dirs():
            if d.is_dir():
                load_presets_into(r, d)
        _DEFAULT = r
    return _DEFAULT
