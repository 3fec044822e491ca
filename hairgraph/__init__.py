"""hairgraph: a node-graph procedural tool for simulation-based cartoon hair animation.

The engine: node declarations (``node``, ``In``, ``Out``, ``Param``), the graph model,
the lazy evaluator and its caches, the ``.hgraph`` format, presets, the registry and the
command line. It never imports Qt. The small scripting API::

    g = hairgraph.load("graphs/wind_demo.hgraph")
    g.set("transition.c", 0.5)
    anim = g.evaluate("transition.animation")
    hairgraph.save(g, "mine.hgraph")
"""

from .context import EvalContext
from .data import wire
from .errors import Cancelled, GraphError, HairgraphError, InputError, NodeFailed, NodeInputError, ParamError
from .schema import In, Out, Param, node

__version__ = "0.1.0"

__all__ = [
    "Cancelled",
    "EvalContext",
    "Graph",
    "GraphError",
    "HairgraphError",
    "In",
    "InputError",
    "NodeFailed",
    "NodeInputError",
    "Out",
    "Param",
    "ParamError",
    "load",
    "new",
    "node",
    "save",
    "wire",
]


def __getattr__(name):
    # The graph layer pulls in networkx and the registry; keep `import hairgraph` light
    # for node modules, which only need the declarations above.
    if name in ("Graph", "load", "save", "new"):
        from . import api

        return getattr(api, name)
    raise AttributeError(name)
