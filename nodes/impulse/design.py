"""The ``impulse.design`` node: the animator's list of force designs, plus a grid of them."""

from __future__ import annotations

from hairgraph import NodeInputError, Out, Param, node
from hairgraph.types import ImpulseDesigns

from ._designs import designs_from_params


@node("impulse.design", version=1, category="Impulse")
class ImpulseDesign:
    """The force impulses the motion database is simulated from: an explicit list and a grid.

    Each design is one impulse: wind (a drag force toward a wind velocity, with seeded
    gusts), a head move (a rigid rotation/translation of the head over a time window,
    moving the roots), or a force on part of the strands (root, middle, tip, uniform or
    an explicit weight profile), with a direction, a magnitude, a start and a duration,
    and optionally the locks it acts on. The grid spans kinds x directions x strengths x
    regions x start times, so a database of hundreds of designs is a few parameters.
    """

    designs = Param(
        [],
        kind="list",
        doc='explicit designs: [{"kind": "wind"|"head_move"|"force", "direction": [x,y,z], "magnitude": m, '
        '"start": s, "duration": s, "region": "tip", "locks": [ids], "rotation_deg": [x,y,z], ...}]',
    )
    grid_kinds = Param(["wind", "force"], kind="list", doc="kinds the grid spans (empty: no grid)")
    grid_directions = Param(8, min=1, max=256, doc="directions evenly around the head, per elevation")
    grid_elevations_deg = Param([0.0], kind="list", doc="elevations of the grid directions", unit="deg")
    grid_strengths = Param([0.5, 1.0], kind="list", doc="multiples of wind_speed / force / head_turn_deg")
    grid_regions = Param(["uniform", "tip"], kind="list", doc="regions the grid's forces act on")
    grid_starts = Param([0.05], kind="list", doc="start times of the grid's impulses", unit="s")
    grid_duration = Param(0.4, min=0.01, max=60.0, doc="duration of each grid impulse", unit="s")
    wind_speed = Param(3.0, min=0.0, max=100.0, doc="air speed of grid wind at strength 1", unit="m/s")
    force = Param(2e-3, min=0.0, max=10.0, doc="force per link of grid forces at strength 1", unit="N")
    head_turn_deg = Param(25.0, min=0.0, max=170.0, doc="head tilt of grid head moves at strength 1", unit="deg")
    drag = Param(2e-3, min=0.0, max=1.0, doc="wind drag per link: force = drag * (v_air - v)", unit="kg/s")
    gust = Param(0.3, min=0.0, max=1.0, doc="relative gust strength of wind (0: steady)")
    gust_frequency = Param(1.5, min=0.0, max=50.0, doc="gust frequency", unit="Hz")
    neck_pivot = Param([0.0, -0.12, -0.02], doc="head-space point head moves rotate about", unit="m")
    seed = Param(0, min=0, max=2**31 - 1, doc="seeds the gust phases")
    impulses = Out(ImpulseDesigns, doc="D designs, structure of arrays")

    def compute(self, **params):
        for key in ("grid_elevations_deg", "grid_strengths", "grid_starts"):
            vals = params[key]
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
                raise NodeInputError(f"{key}: expected a list of numbers")
        return {"impulses": designs_from_params(params)}
