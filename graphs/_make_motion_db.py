"""Writes graphs/motion_db.hgraph: the motion database of the default character.

320 impulse designs (wind, forces on root/middle/tip-weighted parts, head tilts; 16
directions at two elevations, two strengths, two start times) x all 31 demo locks,
simulated for one second and cut into units of 5 frames, saved to out/motion.hgdb.
Run: python graphs/_make_motion_db.py
"""

from pathlib import Path

import hairgraph

g = hairgraph.new()
g.add("mesh.load_head", "head", ui={"pos": [0, 0]})
g.add("hair.build_strands", "strands", ui={"pos": [220, 0]})
g.add(
    "impulse.design",
    "impulses",
    grid_kinds=["wind", "force", "head_move"],
    grid_directions=8,
    grid_elevations_deg=[-20.0, 20.0],
    grid_strengths=[0.5, 1.0],
    grid_regions=["uniform", "middle", "tip"],
    grid_starts=[0.05, 0.25],
    ui={"pos": [220, 160]},
)
g.add("sim.batch", "sim", duration=1.0, ui={"pos": [460, 60]})
g.add("sim.save_db", "save", file="motion.hgdb", ui={"pos": [680, 60]})
g.connect("head.head", "strands.head")
g.connect("strands.model", "sim.model")
g.connect("impulses.impulses", "sim.impulses")
g.connect("sim.db", "save.db")
# The test suite runs every example graph; these make it quick (fewer directions, less time).
g.ui["test_overrides"] = {"impulses.grid_directions": 2, "impulses.grid_elevations_deg": [0.0], "sim.duration": 0.5}
hairgraph.save(g, Path(__file__).with_name("motion_db.hgraph"))
