"""Small hair models and databases for the simulation tests (numpy backend, 6 links)."""

from __future__ import annotations

from hairgraph import EvalContext
from hairgraph_nodes.hair.build_strands import BuildStrands
from hairgraph_nodes.impulse.design import ImpulseDesign
from hairgraph_nodes.mesh.load_head import LoadHead
from hairgraph_nodes.sim.batch import SimBatch


def _defaults(cls):
    return cls.__hairgraph_node__.default_params()


def small_hair():
    """The default hairstyle on the built-in head with 6 links per lock."""
    ctx = EvalContext("t")
    head = LoadHead().compute(**_defaults(LoadHead), ctx=ctx)["head"]
    return BuildStrands().compute(head=head, **{**_defaults(BuildStrands), "links": 6}, ctx=ctx)["model"]


def designs(items, **grid):
    params = {**_defaults(ImpulseDesign), "grid_kinds": [], "designs": items, **grid}
    return ImpulseDesign().compute(**params)["impulses"]


def simulate(hair, imp, ctx=None, **params):
    p = {**_defaults(SimBatch), "backend": "numpy", "duration": 0.5, **params}
    return SimBatch().compute(model=hair, impulses=imp, ctx=ctx or EvalContext("sim"), **p)["db"]
