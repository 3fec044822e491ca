"""hairgraph's built-in node library, one family per subfolder, one node per module.

Registered through the ``hairgraph.nodes`` entry point like any third-party pack:
``node_classes()`` imports the node modules each family's ``__init__.py`` lists in
``NODE_MODULES`` (not files named by a user, nor whatever else lies in the folder) and
returns the classes declared with ``@node``. Node type ``FAMILY.NAME`` lives in
``FAMILY/NAME.py``; a family's other modules are its helpers, and ``common/`` holds the
helpers several families share.
"""

from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType


class NodeLibraryError(LookupError):
    """A family's ``NODE_MODULES`` names a module that is not there or holds no node."""


def family_node_classes(family: ModuleType) -> list[type]:
    """The ``@node`` classes of the modules ``family.NODE_MODULES`` lists, in that order."""
    from hairgraph.schema import NODE_ATTR

    names = getattr(family, "NODE_MODULES", None)
    if not isinstance(names, tuple) or not all(isinstance(n, str) for n in names):
        raise NodeLibraryError(f"{family.__name__}: its __init__.py must list its node modules as NODE_MODULES = (...)")
    found = []
    for name in names:
        qualified = f"{family.__name__}.{name}"
        try:
            module = importlib.import_module(qualified)
        except ModuleNotFoundError as e:
            if e.name != qualified:
                raise  # the module is there; something it imports is not
            raise NodeLibraryError(
                f"{family.__name__}.NODE_MODULES lists {name!r}, but there is no {qualified}"
            ) from None
        classes = [
            obj
            for obj in vars(module).values()
            if isinstance(obj, type) and NODE_ATTR in vars(obj) and obj.__module__ == module.__name__
        ]
        if not classes:
            raise NodeLibraryError(
                f"{family.__name__}.NODE_MODULES lists {name!r}, but {qualified} declares no @node class"
            )
        found.extend(classes)
    return found


def node_classes() -> list[type]:
    found = []
    for fam in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if fam.ispkg and not fam.name.startswith("_"):
            found.extend(family_node_classes(importlib.import_module(f"{__name__}.{fam.name}")))
    return found
