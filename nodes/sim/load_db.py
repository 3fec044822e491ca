"""The ``sim.load_db`` node: a motion database read back from a ``.hgdb`` file."""

from __future__ import annotations

from hairgraph import NodeInputError, Out, Param, node
from hairgraph.types import MotionDB

from ._db_io import load_motion_db


@node("sim.load_db", version=1, category="Simulation")
class LoadDB:
    """Read a motion database saved by ``sim.save_db``, so a farm builds it once and every
    shot reuses it without simulating again."""

    file = Param("motion.hgdb", kind="path", doc="the .hgdb file, relative to the graph")
    db = Out(MotionDB, doc="S units x F frames x K locks")

    def fingerprint(self, params, ctx):
        return ctx.file_fingerprint(params["file"])

    def compute(self, *, file, ctx):
        p = ctx.resolve_input(file)
        if not p.is_file():
            raise NodeInputError(f"{p}: no such database file")
        try:
            return {"db": load_motion_db(p)}
        except ValueError as e:
            raise NodeInputError(str(e)) from None
