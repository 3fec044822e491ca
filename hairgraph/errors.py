"""The project's error types.

``HairgraphError`` is the root; ``InputError`` (bad input: an unreadable, invalid or
unsafe file, a bad ``--set``; exit code 2) names where it is: the file, the node and the
field. ``NodeFailed`` (exit code 1) carries the id of the node that failed while
computing. Node code raises ``NodeInputError`` (or plain ``ValueError``) for bad data
it was given; the evaluator attaches the node id.
"""

from __future__ import annotations


class HairgraphError(Exception):
    """Root of every error hairgraph raises on purpose."""


class InputError(HairgraphError):
    """Bad input: a file, a graph, a parameter or a command-line value. Exit code 2."""

    def __init__(self, message: str, *, file: str | None = None, node: str | None = None, field: str | None = None):
        self.file, self.node, self.field, self.reason = file, node, field, message
        where = []
        if file:
            where.append(str(file))
        if node:
            where.append(f"node {node!r}")
        if field:
            where.append(f"field {field!r}")
        super().__init__(": ".join(where + [message]) if where else message)


class ParamError(InputError):
    """A parameter value outside its declaration (type, range, choices)."""


class GraphError(InputError):
    """A wiring error: an unknown node or port, a wrong type, a cycle, a missing input."""


class NodeInputError(HairgraphError, ValueError):
    """Raised by a node's compute for data it cannot work on (an empty mesh, a NaN)."""


class NodeFailed(HairgraphError):
    """A node failed while computing. Exit code 1."""

    def __init__(self, node_id: str, reason: str):
        self.node_id, self.reason = node_id, reason
        super().__init__(f"node {node_id!r} failed: {reason}")


class Cancelled(HairgraphError):
    """The evaluation was cancelled through its context."""
