"""The .hgraph format: round trips, migration, and hostile files that must fail fast."""

from __future__ import annotations

import json
import time

import pytest

from hairgraph import InputError
from hairgraph.fileformat import dumps, graph_from_document, load, save
from hairgraph.graph import Graph


def _doc(**over):
    doc = {
        "format": "hgraph",
        "version": 1,
        "nodes": {
            "s": {"type": "test.source", "type_version": 1, "params": {"value": 2.0}},
            "a": {"type": "test.add", "type_version": 1, "params": {"k": 1.0}},
        },
        "edges": [["s", "out", "a", "a"]],
        "ui": {"zoom": 1.0},
    }
    doc.update(over)
    return doc


def test_round_trip_is_identical(registry, tmp_path):
    g = graph_from_document(_doc(), "mem", registry)
    g.set_ui("a", pos=[10.0, 20.0])
    p = tmp_path / "g.hgraph"
    save(g, p)
    g2 = load(p, registry)
    assert dumps(g2) == dumps(g) == p.read_text()
    assert g2.evaluate("a.out") == 3.0
    assert json.loads(p.read_text())["nodes"]["a"]["ui"] == {"pos": [10.0, 20.0]}


def test_save_is_atomic_and_leaves_no_temporary_files(registry, tmp_path):
    g = graph_from_document(_doc(), "mem", registry)
    p = tmp_path / "g.hgraph"
    save(g, p)
    save(g, p)
    assert [x.name for x in tmp_path.iterdir()] == ["g.hgraph"]


def test_version_zero_is_migrated(registry):
    v0 = {
        "format": "hgraph",
        "version": 0,
        "nodes": [{"id": "s", "type": "test.source", "params": {"value": 5.0}}, {"id": "a", "type": "test.add"}],
        "links": [{"from": "s.out", "to": "a.a"}],
    }
    g = graph_from_document(v0, "old.hgraph", registry)
    assert g.evaluate("a.out") == 5.0
    assert json.loads(dumps(g))["version"] == 1


def test_node_type_version_migration(registry):
    nt = registry.get("test.add")
    old_version, old_migrations = nt.version, nt.migrations
    nt.version, nt.migrations = 2, {1: lambda p: {("k" if k == "offset" else k): v for k, v in p.items()}}
    try:
        doc = _doc()
        doc["nodes"]["a"] = {"type": "test.add", "type_version": 1, "params": {"offset": 4.0}}
        g = graph_from_document(doc, "m", registry)
        assert g.get("a.k") == 4.0
    finally:
        nt.version, nt.migrations = old_version, old_migrations


@pytest.mark.parametrize(
    "doc,match",
    [
        (_doc(version=2), "newer hairgraph"),
        (_doc(format="blender"), "not a hgraph file"),
        (_doc(nodes={"s": {"type": "os.system", "params": {}}}), "unknown node type 'os.system'"),
        (_doc(nodes={"s": {"type": "__import__('os').system('touch pwned')"}}), "unknown node type"),
        (_doc(nodes={"s": {"type": "test.source", "params": {"value": "__import__('os')"}}}), "expected a number"),
        (_doc(nodes={"s": {"type": "test.source", "params": {"bogus": 1}}}), "no parameter 'bogus'"),
        (_doc(nodes={"s": {"type": "test.source", "params": {"value": 1e300}}}), "above the maximum"),
        (_doc(nodes={"s": {"type": "test.source", "type_version": 9}}), "version 9"),
        (_doc(edges=[["s", "out", "nowhere", "a"]]), "names no node 'nowhere'"),
        (_doc(edges=[["s", "out", "a", "zzz"]]), "no input 'zzz'"),
        (_doc(edges=[["s", "out"]]), "an edge must be"),
        (_doc(nodes={"../x": {"type": "test.source"}}), "slug"),
    ],
)
def test_invalid_documents_name_the_problem(registry, doc, match):
    with pytest.raises(InputError, match=match):
        graph_from_document(doc, "bad.hgraph", registry)


def test_cycles_in_files_are_refused(registry):
    doc = _doc()
    doc["nodes"]["b"] = {"type": "test.add"}
    doc["edges"] = [["a", "out", "b", "a"], ["b", "out", "a", "a"]]
    with pytest.raises(InputError, match="cycle"):
        graph_from_document(doc, "cyc.hgraph", registry)


def test_wrong_wiring_type_in_a_file(registry):
    doc = _doc()
    doc["nodes"]["t"] = {"type": "test.sum"}
    doc["edges"].append(["s", "out", "t", "arr"])
    with pytest.raises(InputError) as e:
        graph_from_document(doc, "types.hgraph", registry)
    assert e.value.node == "t" and e.value.field == "arr"


HOSTILE = {
    "not_json.hgraph": b"this is not json {",
    "binary.hgraph": bytes(range(256)) * 10,
    "deep.hgraph": b"[" * 200_000 + b"]" * 200_000,
    "huge_int.hgraph": b'{"format":"hgraph","version":' + b"9" * 100_000 + b"}",
    "huge_float.hgraph": b'{"format":"hgraph","version":1,"nodes":{"s":{"type":"test.source","params":{"value":1e999}}}}',
    "nan.hgraph": b'{"format":"hgraph","version":1,"nodes":{"s":{"type":"test.source","params":{"value":NaN}}}}',
    "module.hgraph": b'{"format":"hgraph","version":1,"nodes":{"s":{"type":"os.system","params":{}}}}',
    "escape.hgraph": b'{"format":"hgraph","version":1,"nodes":{"s":{"type":"test.source"},'
    b'"w":{"type":"test.write","params":{"file":"../../outside.txt"}}},"edges":[["s","out","w","a"]]}',
    "absolute.hgraph": b'{"format":"hgraph","version":1,"nodes":{"s":{"type":"test.source"},'
    b'"w":{"type":"test.write","params":{"file":"/tmp/pwned.txt"}}},"edges":[["s","out","w","a"]]}',
    "list.hgraph": b"[1, 2, 3]",
    "empty.hgraph": b"",
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_hostile_files_exit_2_with_one_line_fast(run_cli, tmp_path, name):
    p = tmp_path / name
    p.write_bytes(HOSTILE[name])
    t0 = time.perf_counter()
    res = run_cli("run", p, "--out", tmp_path / "out")
    assert time.perf_counter() - t0 < 20
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and name in lines[0] and "Traceback" not in res.stderr
    assert not (tmp_path / "outside.txt").exists() and not (tmp_path / "pwned").exists()


def test_a_million_node_file_is_refused_fast(run_cli, tmp_path):
    nodes = ",".join(f'"n{i}":{{"type":"test.source"}}' for i in range(1_000_000))
    p = tmp_path / "million.hgraph"
    p.write_text('{"format":"hgraph","version":1,"nodes":{' + nodes + "}}")
    t0 = time.perf_counter()
    res = run_cli("validate", p)
    assert time.perf_counter() - t0 < 20
    assert res.returncode == 2 and "million.hgraph" in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_input_paths_resolve_beside_the_graph_file(registry, tmp_path):
    sub = tmp_path / "project"
    sub.mkdir()
    (sub / "data.txt").write_text("12345")
    g = Graph(registry)
    g.add("test.read", "r", path="data.txt")
    save(g, sub / "g.hgraph")
    assert load(sub / "g.hgraph", registry).evaluate("r.out") == 5.0


def test_a_version_bump_without_a_rule_keeps_the_parameters(registry):
    nt = registry.get("test.add")
    old = nt.version
    nt.version = 3  # e.g. the output changed for the same inputs: only the cache key moves
    try:
        doc = _doc()
        doc["nodes"]["a"]["type_version"] = 1
        g = graph_from_document(doc, "m", registry)
        assert g.get("a.k") == 1.0 and json.loads(dumps(g))["nodes"]["a"]["type_version"] == 3
    finally:
        nt.version = old


def test_check_input_files_names_each_missing_file(registry, tmp_path):
    from hairgraph import Out, Param, node
    from hairgraph.fileformat import check_input_files

    @node("test.read_many", category="Test")
    class ReadMany:
        """Reads several files."""

        files = Param([], kind="paths")
        out = Out(float)

        def compute(self, *, files):
            return {"out": float(len(files))}

    registry.register(ReadMany)
    g = Graph(registry)
    g.add("test.read", "one", path="data.txt")
    g.add("test.read", "builtin", path="builtin:head")
    g.add("test.read_many", "many", files=["a.txt", "sub/b.txt"])
    save(g, tmp_path / "g.hgraph")
    g = load(tmp_path / "g.hgraph", registry)
    for name, node_id, field in [("a.txt", "many", "files"), ("b.txt", "many", "files"), ("data.txt", "one", "path")]:
        with pytest.raises(InputError, match=name) as e:
            check_input_files(g)
        assert (e.value.node, e.value.field, e.value.file) == (node_id, field, str(tmp_path / "g.hgraph"))
        (tmp_path / "sub").mkdir(exist_ok=True)
        (tmp_path / ("sub/" if name == "b.txt" else "") / name).write_text("x")
    check_input_files(g)  # all there now; builtin: values are not files
