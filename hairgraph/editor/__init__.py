"""hairgraph's Qt node editor (PySide6 and pyqtgraph are imported only in this package).

``main(args)`` is what ``hairgraph editor [FILE] [--screenshot PNG]`` calls. The package
is split by concern: ``undo`` (the document and its undoable commands over the Graph),
``canvas`` (nodes and wires), ``params`` (widgets from parameter declarations),
``worker`` (background evaluation), ``viewers`` and ``render2d`` (what the graph made),
``search`` (add a node by typing), ``lock_editor`` and ``sketch_tool`` (the animator's
two drawing tools), and ``app`` (the window and the document lifecycle).
"""

from __future__ import annotations


def main(args) -> int:
    from .app import run

    return run(args)


__all__ = ["main"]
