"""The ``sim.save_db`` node: the motion database written to a compact ``.hgdb`` file."""

from __future__ import annotations

from hairgraph import In, Out, Param, node
from hairgraph.types import MotionDB

from ._db_io import save_motion_db


@node("sim.save_db", version=1, category="Simulation", side_effect=True)
class SaveDB:
    """Write the motion database under the output folder (see ``_db_io`` for the encoding:
    segment directions to a tenth of a degree, lengths exact, 7 to 10 kB a unit)."""

    db = In(MotionDB, doc="the database to save")
    file = Param("motion.hgdb", kind="outpath", doc="file name under --out")
    path = Out(str, doc="where it was written")

    def compute(self, db, *, file, ctx):
        target = ctx.output_path(file)
        size = save_motion_db(db, target)
        ctx.progress(1.0, f"{db.n_units} units, {size / 1e6:.2f} MB")
        return {"path": str(target)}
