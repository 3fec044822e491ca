"""hairgraph.layout.layered_positions: every wire runs left to right, cards never overlap,
the same graph always gets the same positions, and the shipped graphs are saved laid out."""

from __future__ import annotations

import json

import pytest

import hairgraph
from hairgraph.graph import Graph
from hairgraph.layout import CARD_WIDTH, card_height, layered_positions
from tests.conftest import ROOT

GRAPHS = sorted((ROOT / "graphs").glob("*.hgraph"))


def _backward_wires(g, pos) -> list:
    return [e for e in g.edges if not pos[e.src][0] + CARD_WIDTH < pos[e.dst][0]]


def _overlaps(g, pos) -> list:
    cards = {n: (x, y, x + CARD_WIDTH, y + card_height(g.nodes[n].type)) for n, (x, y) in pos.items()}
    ids = sorted(cards)
    return [
        (a, b)
        for i, a in enumerate(ids)
        for b in ids[i + 1 :]
        if cards[a][0] < cards[b][2]
        and cards[b][0] < cards[a][2]
        and cards[a][1] < cards[b][3]
        and cards[b][1] < cards[a][3]
    ]


def _many_ends(registry, order=None) -> Graph:
    """Three sources, three sinks, a wire skipping columns and a node on its own."""
    nodes = [
        ("s1", "test.source"),
        ("s2", "test.source"),
        ("s3", "test.source"),
        ("add1", "test.add"),
        ("add2", "test.add"),
        ("add3", "test.add"),
        ("arr", "test.array"),
        ("sum", "test.sum"),
        ("alone", "test.source"),
    ]
    wires = [
        ("s1.out", "add1.a"),
        ("s2.out", "add1.b"),
        ("add1.out", "add2.a"),
        ("s3.out", "add2.b"),
        ("s3.out", "arr.x"),
        ("arr.out", "sum.arr"),
        ("s1.out", "add3.a"),
        ("add2.out", "add3.b"),
    ]
    g = Graph(registry)
    for nid, t in nodes if order is None else [nodes[i] for i in order]:
        g.add(t, nid)
    for a, b in wires if order is None else wires[::-1]:
        g.connect(a, b)
    return g


def test_several_sources_and_sinks_wires_left_to_right_no_overlaps(registry):
    g = _many_ends(registry)
    pos = layered_positions(g)
    assert set(pos) == set(g.nodes)
    assert not _backward_wires(g, pos)
    assert not _overlaps(g, pos)
    assert min(x for x, _ in pos.values()) == 0 and min(y for _, y in pos.values()) == 0
    assert pos["s1"][0] < pos["add1"][0] < pos["add2"][0] < pos["add3"][0]


def test_deterministic_whatever_order_the_graph_was_built_in(registry):
    first = layered_positions(_many_ends(registry))
    assert layered_positions(_many_ends(registry)) == first
    assert layered_positions(_many_ends(registry, order=[8, 7, 6, 5, 4, 3, 2, 1, 0])) == first


def test_empty_graph(registry):
    assert layered_positions(Graph(registry)) == {}


@pytest.mark.parametrize("path", GRAPHS, ids=[p.stem for p in GRAPHS])
def test_shipped_graphs_are_saved_laid_out(path):
    g = hairgraph.load(path)
    pos = layered_positions(g)
    assert not _backward_wires(g, pos)
    assert not _overlaps(g, pos)
    saved = {nid: tuple(n["ui"]["pos"]) for nid, n in json.loads(path.read_text())["nodes"].items()}
    assert saved == pos, "lay the graphs out again: python tools/make_graphs.py --positions"
