"""The command line as users call it: run, --set, report.json, exit codes, nodes, bench."""

from __future__ import annotations

import json

from hairgraph.fileformat import save
from hairgraph.graph import Graph


def _graph_file(registry, tmp_path, counter=None, fail=False, crash=False):
    g = Graph(registry)
    g.add("test.source", "s", value=2.0, counter=counter.path if counter else "")
    g.add("test.add", "a", k=1.0, counter=counter.path if counter else "")
    g.add("test.write", "w", file="result.txt")
    g.connect("s.out", "a.a")
    g.connect("a.out", "w.a")
    if fail:
        g.add("test.fail", "broken", reason="the lock layout is empty", crash=crash)
    p = tmp_path / "g.hgraph"
    save(g, p)
    return p


def test_run_writes_report_and_outputs_then_reuses_the_disk_cache(run_cli, registry, tmp_path, counter):
    p = _graph_file(registry, tmp_path, counter)
    out = tmp_path / "out"
    res = run_cli("run", p, "--out", out)
    assert res.returncode == 0, res.stderr
    assert (out / "result.txt").read_text() == "3.0"
    report = json.loads((out / "report.json").read_text())
    assert {n["id"] for n in report["nodes"]} == {"s", "a", "w"}
    assert all(set(n) >= {"id", "type", "seconds", "cached"} for n in report["nodes"])
    assert report["matches"] == []
    res = run_cli("run", p, "--out", out, "--json")
    report = json.loads(res.stdout)
    # pull-based: the export already wrote its file from the same inputs, so nothing
    # upstream of it is even visited; the report still lists every node
    visited = {n["id"]: n["cached"] for n in report["nodes"] if n.get("cache") != "not needed"}
    assert visited == {"w": True} and [n["id"] for n in report["nodes"]] == ["s", "a", "w"]
    assert all(n["cached"] for n in report["nodes"])
    assert counter() == {"src": 1, "add": 1}
    # a deleted output is written again, from the cached upstream value
    (out / "result.txt").unlink()
    report = json.loads(run_cli("run", p, "--out", out, "--json").stdout)
    visited = {n["id"]: n["cached"] for n in report["nodes"] if n.get("cache") != "not needed"}
    assert visited == {"a": True, "w": False}
    assert (out / "result.txt").read_text() == "3.0" and counter() == {"src": 1, "add": 1}
    # the same graph into another folder writes there too
    assert run_cli("run", p, "--out", tmp_path / "elsewhere").returncode == 0
    assert (tmp_path / "elsewhere" / "result.txt").read_text() == "3.0"


def test_set_overrides_a_parameter(run_cli, registry, tmp_path):
    p = _graph_file(registry, tmp_path)
    res = run_cli("run", p, "--out", tmp_path / "o", "--set", "a.k=10", "--no-cache")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "o" / "result.txt").read_text() == "12.0"


def test_bad_set_values_exit_2_with_one_line(run_cli, registry, tmp_path):
    p = _graph_file(registry, tmp_path)
    for expr, words in [
        ("a.k=lots", "expected a number"),
        ("a.nope=1", "no parameter"),
        ("ghost.k=1", "no node"),
        ("justtext", "NODE.PARAM=VALUE"),
        ("w.file=../../x.txt", "climbs out"),
    ]:
        res = run_cli("run", p, "--out", tmp_path / "o", "--set", expr)
        assert res.returncode == 2, (expr, res.stderr)
        assert words in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_node_threads_one_runs_the_same_and_a_bad_count_exits_2(run_cli, registry, tmp_path):
    p = _graph_file(registry, tmp_path)
    res = run_cli("run", p, "--out", tmp_path / "o", "--no-cache", "--node-threads", "1")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "o" / "result.txt").read_text() == "3.0"
    for args, env, words in [
        (["--node-threads", "0"], {}, "--node-threads must be at least 1"),
        ([], {"HAIRGRAPH_NODE_THREADS": "many"}, "HAIRGRAPH_NODE_THREADS must be a whole number"),
    ]:
        res = run_cli("run", p, "--out", tmp_path / "o", "--no-cache", *args, **env)
        assert res.returncode == 2, (args, env, res.stderr)
        assert words in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_a_failing_node_exits_1_naming_it_and_still_runs_the_rest(run_cli, registry, tmp_path):
    p = _graph_file(registry, tmp_path, fail=True, crash=True)
    out = tmp_path / "out"
    res = run_cli("run", p, "--out", out)
    assert res.returncode == 1
    assert "node 'broken' failed: RuntimeError: the lock layout is empty" in res.stderr
    assert (out / "result.txt").read_text() == "3.0"
    assert json.loads((out / "report.json").read_text())["errors"][0]["id"] == "broken"


def test_validate_and_missing_files(run_cli, registry, tmp_path):
    p = _graph_file(registry, tmp_path)
    assert run_cli("validate", p).returncode == 0
    res = run_cli("validate", tmp_path / "nope.hgraph")
    assert res.returncode == 2 and "no such file" in res.stderr
    res = run_cli("run", tmp_path, "--out", tmp_path / "o")
    assert res.returncode == 2 and "folder" in res.stderr


def test_nodes_json_lists_ports_and_params(run_cli):
    res = run_cli("nodes", "--json")
    assert res.returncode == 0
    types = {t["type"]: t for t in json.loads(res.stdout)["nodes"]}
    src = types["test.source"]
    assert src["params"][0] == {
        "name": "value",
        "kind": "float",
        "default": 1.0,
        "doc": "the number",
        "min": -1e9,
        "max": 1e9,
    }
    assert types["test.add"]["inputs"][0] == {"name": "a", "type": "float", "optional": False, "doc": ""}


def test_bench_counts_below_one_are_one_line_and_exit_2(run_cli):
    for args in (("pipeline", "--repeats", "0"), ("sim", "--chains", "-3"), ("sim", "--designs", "0")):
        res = run_cli("bench", *args)
        assert res.returncode == 2, res.stderr
        assert res.stderr.strip().splitlines() == [f"hairgraph: {args[1]}: {args[2]} must be at least 1"]


def test_bench_engine_json(run_cli):
    res = run_cli("bench", "engine", "--json", "--repeats", "3")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["bench"] == "engine" and out["machine"]["cores"] >= 1
    assert {"chain_cold", "chain_unchanged", "chain_change_mid", "fan_cold", "fan_unchanged", "fan_change_mid"} <= set(
        out["results"]
    )
    assert out["chain_recomputed_after_change"] == 500 and out["fan_recomputed_after_change"] == 1
    for r in out["results"].values():
        assert set(r) == {"seconds", "rate", "unit", "repeats"} and r["seconds"] > 0


def test_usage_errors_exit_2(run_cli):
    res = run_cli("frobnicate")
    assert res.returncode == 2 and "Traceback" not in res.stderr


def test_the_editor_refuses_a_missing_or_broken_file_in_one_line_exit_2(run_cli, tmp_path):
    broken = tmp_path / "broken.hgraph"
    broken.write_text("{")
    cases = {
        tmp_path / "missing.hgraph": "missing.hgraph: no such file",
        tmp_path: "is a folder, not a file",
        broken: "broken.hgraph: not valid JSON",
    }
    for path, why in cases.items():
        res = run_cli("editor", path, "--screenshot", tmp_path / "shot.png", QT_QPA_PLATFORM="offscreen")
        assert res.returncode == 2, res.stderr  # not Qt's abort on a thread left running
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and why in lines[0], res.stderr
    assert not (tmp_path / "shot.png").exists()


def test_the_editors_cache_options_are_run_s(run_cli, tmp_path):
    shot = tmp_path / "shot.png"
    res = run_cli("editor", "--screenshot", shot, "--cache-size", "5XB", QT_QPA_PLATFORM="offscreen")
    assert res.returncode == 2 and res.stderr.strip().startswith("hairgraph: --cache-size: '5XB' is not a size")
    (tmp_path / "a_file").write_text("x")
    res = run_cli("editor", "--screenshot", shot, "--cache", tmp_path / "a_file", QT_QPA_PLATFORM="offscreen")
    assert res.returncode == 2 and "--cache names a file, not a folder" in res.stderr
    res = run_cli("editor", "--no-cache", "--cache", tmp_path, QT_QPA_PLATFORM="offscreen")
    assert res.returncode == 2 and "not allowed with argument" in res.stderr  # argparse: one or the other
    assert not shot.exists()
    # a cache that cannot be made: said once, and the editor goes on with memory only
    res = run_cli(
        "editor", "--screenshot", shot, "--cache", tmp_path / "a_file" / "c", QT_QPA_PLATFORM="offscreen", timeout=300
    )
    assert res.returncode == 0, res.stderr
    assert "cannot be written" in res.stderr and "memory only" in res.stderr and shot.exists()


def test_a_cache_that_cannot_be_written_is_a_warning_not_a_failure(run_cli, registry, tmp_path):
    p = _graph_file(registry, tmp_path)
    (tmp_path / "a_file").write_text("x")
    res = run_cli("run", p, "--out", tmp_path / "out", "--cache", tmp_path / "a_file" / "cache", "--quiet")
    assert res.returncode == 0, res.stderr
    assert "results could not be stored in the cache" in res.stderr
    assert (tmp_path / "out" / "report.json").exists()


def test_run_options_are_checked_before_anything_is_made(run_cli, registry, tmp_path):
    p = _graph_file(registry, tmp_path)
    for flag in ("--workers", "--node-threads"):
        res = run_cli("run", p, "--out", tmp_path / "out", flag, "0")
        assert res.returncode == 2 and res.stderr.strip() == f"hairgraph: {flag} must be at least 1"
    assert not (tmp_path / "out").exists()


def test_a_node_refusing_its_input_is_bad_input_exit_2(run_cli, registry, tmp_path):
    p = _graph_file(registry, tmp_path, fail=True)  # NodeInputError: a broken file, a NaN...
    res = run_cli("run", p, "--out", tmp_path / "out")
    assert res.returncode == 2
    assert "node 'broken' failed: the lock layout is empty" in res.stderr and "Traceback" not in res.stderr
    assert (tmp_path / "out" / "result.txt").read_text() == "3.0"  # the rest still ran


def test_a_missing_sketch_file_in_a_real_graph_exits_2_naming_node_and_file(run_cli, tmp_path):
    from tests.conftest import ROOT

    res = run_cli(
        "run", ROOT / "graphs" / "wind_demo.hgraph", "--out", tmp_path / "o", "--quiet",
        "--set", 'sketches.paths=["sketches/missing.sketch.json"]',
    )  # fmt: skip
    assert res.returncode == 2
    line = [ln for ln in res.stderr.splitlines() if "failed" in ln]
    assert len(line) == 1 and "'sketches'" in line[0] and "missing.sketch.json" in line[0]


def test_locks_and_sketch_template_refuse_a_graph_without_the_nodes_they_need(run_cli, registry, tmp_path):
    p = _graph_file(registry, tmp_path)
    for args, words in [
        (("locks", p), "no hair.build_strands node"),
        (("locks", p, "--json"), "no hair.build_strands node"),
        (("sketch-template", p, "--frame", "0", "--out", tmp_path / "t.svg"), "no timeline.transition node"),
    ]:
        res = run_cli(*args, "--no-cache")
        assert res.returncode == 2, (args, res.stderr)
        assert words in res.stderr and str(p) in res.stderr, res.stderr
        assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert not (tmp_path / "t.svg").exists()


def test_help_names_the_sketch_commands(run_cli):
    res = run_cli("--help")
    assert res.returncode == 0 and "locks" in res.stdout and "sketch-template" in res.stdout


def test_no_command_points_at_the_help(run_cli):
    res = run_cli()
    assert res.returncode == 2 and "see 'hairgraph --help'" in res.stderr, res.stderr
    res = run_cli("run")
    assert res.returncode == 2 and "see 'hairgraph run --help'" in res.stderr, res.stderr


def test_nodes_text_shows_ports_and_params_and_wraps_docs_at_words(run_cli):
    text = run_cli("nodes").stdout
    types = {t["type"]: t for t in json.loads(run_cli("nodes", "--json").stdout)["nodes"]}
    blocks = {b.splitlines()[0].split()[0]: b.splitlines() for b in text.strip().split("\n\n")}
    assert set(blocks) == set(types)
    assert "  param  value = 1.0 [-1000000000.0, 1000000000.0] - the number" in blocks["test.source"]
    assert "  in     b: float (optional)" in blocks["test.add"] and "  out    out: float" in blocks["test.add"]
    choices = [p for t in types.values() for p in t["params"] if "choices" in p][0]
    assert any(
        f"{choices['name']} = " in ln and json.dumps(choices["choices"][-1]) in ln for b in blocks.values() for ln in b
    )
    for tid, lines in blocks.items():
        ports = [i for i, ln in enumerate(lines) if ln.split()[0] in ("in", "out", "param")]
        doc = lines[1 : ports[0] if ports else None]
        assert all(len(ln) <= 88 for ln in doc), tid
        assert " ".join(ln.strip() for ln in doc) == " ".join(types[tid]["doc"].split()), tid  # every word, none cut


def _wind_demo_copy(tmp_path, **changes):
    import shutil

    from tests.conftest import ROOT

    shutil.copytree(ROOT / "graphs" / "sketches", tmp_path / "sketches", dirs_exist_ok=True)
    doc = json.loads((ROOT / "graphs" / "wind_demo.hgraph").read_text())
    for ref, value in changes.items():
        nid, param = ref.split("__")
        doc["nodes"][nid]["params"][param] = value
    p = tmp_path / "wind_demo.hgraph"
    p.write_text(json.dumps(doc))
    return p


def test_validate_refuses_a_graph_whose_input_file_is_missing(run_cli, tmp_path):
    res = run_cli("validate", _wind_demo_copy(tmp_path))
    assert res.returncode == 0 and "ok" in res.stdout, res.stderr
    res = run_cli("validate", _wind_demo_copy(tmp_path, head__path="heads/missing_head.obj"))
    assert res.returncode == 2, res.stdout
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "missing_head.obj" in lines[0], res.stderr
    assert "node 'head'" in lines[0] and "field 'path'" in lines[0] and "wind_demo.hgraph" in lines[0]
    # a missing sketch among sketch.load's paths
    paths = ["sketches/wind_1.sketch.json", "sketches/gone.sketch.json"]
    res = run_cli("validate", _wind_demo_copy(tmp_path, sketches__paths=paths))
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "gone.sketch.json" in lines[0], res.stderr
    assert "node 'sketches'" in lines[0] and "field 'paths'" in lines[0]


def test_run_on_bad_input_prints_one_line(run_cli, registry, tmp_path):
    broken = tmp_path / "broken.hgraph"
    broken.write_text('{"format": "hgraph", "version": 1, "nodes": {"a": {"type": "test.source", "params": {"x": 1}}}}')
    res = run_cli("run", broken, "--out", tmp_path / "o")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "broken.hgraph" in res.stderr and "'a'" in res.stderr
    # a node refusing its input while the graph runs: one line too, without --quiet
    res = run_cli("run", _graph_file(registry, tmp_path, fail=True), "--out", tmp_path / "o")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "node 'broken' failed: the lock layout is empty" in res.stderr


def test_a_cached_run_says_the_warnings_of_the_results_it_reuses(run_cli, registry, tmp_path):
    g = Graph(registry)
    g.add("test.source", "s", value=2.0)
    g.add("test.warn", "warned", message="key frame 95, lock 'side_r2': the stroke is 30 px too long")
    g.add("test.write", "w", file="result.txt")
    g.connect("s.out", "warned.a")
    g.connect("warned.out", "w.a")
    p = tmp_path / "g.hgraph"
    save(g, p)
    out, cache = tmp_path / "out", tmp_path / "cache"
    first = run_cli("run", p, "--out", out, "--cache", cache)
    assert first.returncode == 0, first.stderr
    assert "warning: node 'warned': key frame 95, lock 'side_r2'" in first.stderr
    again = run_cli("run", p, "--out", out, "--cache", cache)  # every output already written: nothing needed
    assert again.returncode == 0, again.stderr
    assert "warning: node 'warned' (kept with its cached result): key frame 95, lock 'side_r2'" in again.stderr
    assert "; 1 warning; report:" in first.stderr and "; 1 warning; report:" in again.stderr  # counted in the summary
    assert again.stderr.count("lock 'side_r2'") == 1  # said once
    rows = {n["id"]: n for n in json.loads((out / "report.json").read_text())["nodes"]}
    assert rows["warned"]["status"] == "not needed"
    assert rows["warned"]["warnings"] == ["key frame 95, lock 'side_r2': the stroke is 30 px too long"]
