"""Where a graph's nodes go on the editor's canvas: a layered layout, left to right by dataflow.

This module owns the node cards' geometry as the layout plans it (the editor's canvas
draws its cards from the same numbers) and ``layered_positions``, which gives every
node a top-left corner so that every wire runs left to right: networkx's topological
generations are the columns (a node that feeds only later columns moves right, next to
its first consumer), a few barycenter sweeps order each column to reduce crossings
(wires spanning several columns count through placeholder nodes), and each column is
placed as close as it can to the ports it connects to without overlapping. It is pure
(no Qt) and deterministic: the same graph gives the same positions, so the editor's
"Lay out graph" command and tools/make_graphs.py agree.
"""

from __future__ import annotations

import networkx as nx

# The node card (hairgraph/editor/canvas.py draws it from these): a header, one row per
# port (inputs on the left, outputs on the right), a footer with the type and the state.
CARD_WIDTH = 190.0
CARD_HEADER = 26.0
CARD_ROW = 20.0
CARD_BODY_PAD = 6.0
CARD_FOOTER = 18.0

COLUMN_GAP = 90.0  # room for the wires' curves between columns
ROW_GAP = 36.0
SWEEPS = 12


def card_height(node_type) -> float:
    rows = max(len(node_type.inputs), len(node_type.outputs), 1)
    return CARD_HEADER + rows * CARD_ROW + CARD_BODY_PAD + CARD_FOOTER


def port_offset(index: int) -> float:
    """The y of the ``index``-th port below the card's top."""
    return CARD_HEADER + (index + 0.5) * CARD_ROW + CARD_BODY_PAD / 2


def _layers(dag: nx.DiGraph) -> dict:
    """Column per node: its topological generation (every wire goes at least one column
    right), then each node that feeds something moved right up to the column before its
    earliest consumer: a source or a side branch (impulses, the camera track) sits next
    to what it feeds instead of in column 0 with a wire across the whole graph."""
    layer = {n: i for i, gen in enumerate(nx.topological_generations(dag)) for n in gen}
    for n in reversed(list(nx.lexicographical_topological_sort(dag))):
        if dag.out_degree(n):
            layer[n] = max(layer[n], min(layer[s] for s in dag.successors(n)) - 1)
    return layer


def _walk_order(dag: nx.DiGraph) -> dict:
    """{node: rank} in the order a depth-first walk meets the nodes, from the sources
    and through the successors in name order: chains come out together."""
    rank: dict = {}
    for root in sorted(n for n in dag if dag.in_degree(n) == 0):
        stack = [root]
        while stack:
            n = stack.pop()
            if n not in rank:
                rank[n] = len(rank)
                stack.extend(sorted(dag.successors(n), reverse=True))
    return rank


def _crossings(order: list[list], edges_between: list[list[tuple]]) -> int:
    total = 0
    for i, pairs in enumerate(edges_between):
        pos_a = {n: k for k, n in enumerate(order[i])}
        pos_b = {n: k for k, n in enumerate(order[i + 1])}
        e = sorted((pos_a[a], pos_b[b]) for a, b in pairs)
        for x in range(len(e)):
            for y in range(x + 1, len(e)):
                if e[x][0] < e[y][0] and e[x][1] > e[y][1]:
                    total += 1
    return total


def _sweep(order: list[list], up: dict, down: dict, downward: bool) -> list[list]:
    """One barycenter pass: each column sorted by the mean position of its neighbours in
    the column before it (``downward``: left to right) or after it."""
    order = [list(col) for col in order]
    rng = range(1, len(order)) if downward else range(len(order) - 2, -1, -1)
    for i in rng:
        ref = {n: k for k, n in enumerate(order[i - 1] if downward else order[i + 1])}
        nbrs = up if downward else down

        def key(n, i=i, ref=ref, nbrs=nbrs):
            ks = [ref[m] for m in nbrs.get(n, ()) if m in ref]
            # nodes without neighbours there keep their place
            return (sum(ks) / len(ks) if ks else order[i].index(n), order[i].index(n))

        order[i] = sorted(order[i], key=key)
    return order


def _pack(desired: list[float], heights: list[float], gap: float) -> list[float]:
    """Tops as close as possible (least squares) to ``desired``, in the given order,
    each card below the one before: pool-adjacent-violators on the tops shifted by the
    room the cards above take."""
    offsets, acc = [], 0.0
    for h in heights:
        offsets.append(acc)
        acc += h + gap
    blocks: list[list[float]] = []  # [mean, weight]
    for d, o in zip(desired, offsets):
        blocks.append([d - o, 1.0])
        while len(blocks) > 1 and blocks[-2][0] > blocks[-1][0]:
            m2, w2 = blocks.pop()
            m1, w1 = blocks.pop()
            blocks.append([(m1 * w1 + m2 * w2) / (w1 + w2), w1 + w2])
    z = [m for m, w in blocks for _ in range(int(w))]
    return [zi + o for zi, o in zip(z, offsets)]


def layered_positions(graph, *, column_gap: float = COLUMN_GAP, row_gap: float = ROW_GAP) -> dict:
    """{node id: (x, y)}: each node's top-left corner on the canvas, wires left to right.

    ``graph``: a hairgraph Graph. Every edge's source lies in a column left of its
    destination's, with at least ``column_gap`` between a card's right side and the
    next column; cards in a column are at least ``row_gap`` apart. The top-left card
    is at (0, 0) or below it."""
    ids = sorted(graph.nodes)
    if not ids:
        return {}
    dag = nx.DiGraph()
    dag.add_nodes_from(ids)
    dag.add_edges_from((e.src, e.dst) for e in graph.edges)
    layer = _layers(dag)
    n_layers = max(layer.values()) + 1
    height = {n: card_height(graph.nodes[n].type) for n in ids}

    # Wires spanning several columns go through a placeholder in each column between,
    # so the sweeps see (and untangle) them too.
    up: dict = {}
    down: dict = {}
    spans = []
    for a, b in sorted(dag.edges):
        chain = [a] + [("via", a, b, k) for k in range(layer[a] + 1, layer[b])] + [b]
        for k, n in enumerate(chain[1:-1], start=layer[a] + 1):
            layer[n] = k
        for u, v in zip(chain, chain[1:]):
            down.setdefault(u, []).append(v)
            up.setdefault(v, []).append(u)
            spans.append((u, v))

    # First order: a depth-first walk's (a placeholder where its wire starts), which
    # already keeps chains together; the sweeps improve on it.
    rank = _walk_order(dag)
    columns: list[list] = [[] for _ in range(n_layers)]
    for n in sorted(layer, key=lambda n: (rank[n[1]] if isinstance(n, tuple) else rank[n], str(n))):
        columns[layer[n]].append(n)
    between = [[] for _ in range(n_layers - 1)]
    for u, v in spans:
        between[layer[u]].append((u, v))

    best, best_cross = columns, _crossings(columns, between)
    order = columns
    for s in range(SWEEPS):
        order = _sweep(order, up, down, downward=s % 2 == 0)
        c = _crossings(order, between)
        if c < best_cross:
            best, best_cross = order, c

    # Columns: each as wide as its widest card (all cards are CARD_WIDTH wide).
    x_of = [k * (CARD_WIDTH + column_gap) for k in range(n_layers)]

    # Rows: columns left to right, each card's top where its wires into it would run
    # straight (the mean of its feeding ports' y), then a pass right to left for the
    # cards fed by nothing (sources), which line up with the ports they feed.
    port_drop: dict = {}  # (src, dst): how far below src's top dst's top is when their first wire is level
    for e in graph.edges:
        out_row = list(graph.nodes[e.src].type.outputs).index(e.src_port)
        in_row = list(graph.nodes[e.dst].type.inputs).index(e.dst_port)
        port_drop.setdefault((e.src, e.dst), port_offset(out_row) - port_offset(in_row))
    real = [[n for n in col if not isinstance(n, tuple)] for col in best]
    y: dict = {}

    def place(col, desired):
        tops = _pack([desired[n] for n in col], [height[n] for n in col], row_gap)
        for n, t in zip(col, tops):
            y[n] = t

    for col in real:
        desired = {}
        for k, n in enumerate(col):
            feeds = [y[a] + port_drop[(a, n)] for a in dag.predecessors(n) if a in y]
            prev = desired[col[k - 1]] + height[col[k - 1]] + row_gap if k else 0.0
            desired[n] = sum(feeds) / len(feeds) if feeds else prev
        place(col, desired)
    for col in reversed(real):
        if not any(dag.in_degree(n) == 0 for n in col):
            continue
        desired = {}
        for n in col:
            fed = [y[b] - port_drop[(n, b)] for b in dag.successors(n)] if dag.in_degree(n) == 0 else []
            desired[n] = sum(fed) / len(fed) if fed else y[n]
        place(col, desired)

    top = min(y.values())
    return {n: (float(round(x_of[layer[n]])), float(round(y[n] - top))) for n in ids}
