"""hairgraph's built-in node library, one family per subfolder, one node per module.

Registered through the ``hairgraph.nodes`` entry point like any third-party pack:
``node_classes()`` imports this package's node modules (not files named by a user:
only modules inside this package) and returns the classes declared with ``@node``.
"""

from __future__ import annotations

import importlib
import pkgutil


def node_classes() -> list[type]:
    from hairgraph.schema import NODE_ATTR

    found = []
    for fam in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if not fam.ispkg or fam.name.startswith("_"):
            continue
        family = importlib.import_module(f"{__name__}.{fam.name}")
        for mod in sorted(pkgutil.iter_modules(family.__path__), key=lambda m: m.name):
            if mod.name.startswith("_") or mod.ispkg:
                continue
            module = importlib.import_module(f"{family.__name__}.{mod.name}")
            for obj in vars(module).values():
                if isinstance(obj, type) and NODE_ATTR in vars(obj) and obj.__module__ == module.__name__:
                    found.append(obj)
    return found
