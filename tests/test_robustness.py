"""Hard to break: fuzzed files, SIGKILL in the middle of saves and cache writes, shared caches."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hairgraph import HairgraphError
from hairgraph.fileformat import graph_from_document, parse_json_document
from hairgraph.presets import add_preset
from hairgraph.registry import Registry
from tests.conftest import ROOT, cli_env
from tests.support import counting_pack


def _registry():
    r = Registry()
    for c in counting_pack.node_classes():
        r.register(c)
    return r


VALID = {
    "format": "hgraph",
    "version": 1,
    "nodes": {
        "s": {"type": "test.source", "type_version": 1, "params": {"value": 2.0}},
        "a": {"type": "test.add", "params": {"k": 1.0}},
        "w": {"type": "test.write", "params": {"file": "r.txt"}},
    },
    "edges": [["s", "out", "a", "a"], ["a", "out", "w", "a"]],
    "ui": {},
}

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=20,
)


def _mutate(doc, path, value):
    """Replace the value at ``path`` (a list of keys/indices, followed as far as it goes)."""
    doc = json.loads(json.dumps(doc))
    cur = doc
    for i, key in enumerate(path):
        if isinstance(cur, dict) and cur:
            k = sorted(cur)[key % len(cur)]
            if i == len(path) - 1 or not isinstance(cur[k], (dict, list)):
                cur[k] = value
                return doc
            cur = cur[k]
        elif isinstance(cur, list) and cur:
            j = key % len(cur)
            if i == len(path) - 1 or not isinstance(cur[j], (dict, list)):
                cur[j] = value
                return doc
            cur = cur[j]
        else:
            return doc
    return doc


@settings(max_examples=1500, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
@given(path=st.lists(st.integers(min_value=0, max_value=50), min_size=1, max_size=5), value=json_values)
def test_mutated_graph_documents_load_or_fail_with_our_error(path, value):
    reg = _registry()
    doc = _mutate(VALID, path, value)
    try:
        g = graph_from_document(doc, "fuzz.hgraph", reg)
    except HairgraphError:
        return
    assert set(g.nodes) <= set(doc["nodes"])


@settings(max_examples=1500, deadline=2000)
@given(data=st.binary(max_size=400) | st.text(max_size=400).map(str.encode))
def test_random_bytes_parse_or_fail_with_our_error(data):
    try:
        parse_json_document(data, "fuzz.hgraph")
    except HairgraphError:
        pass


@settings(max_examples=500, deadline=2000)
@given(data=st.binary(max_size=300))
def test_byte_flips_of_a_valid_file_fail_cleanly(data):
    blob = bytearray(json.dumps(VALID).encode())
    for i, b in enumerate(data[:20]):
        blob[(i * 7919 + b) % len(blob)] = b
    try:
        graph_from_document(parse_json_document(bytes(blob), "f.hgraph"), "f.hgraph", _registry())
    except HairgraphError:
        pass


PRESET = {
    "format": "hgpreset",
    "version": 1,
    "kind": "subgraph",
    "name": "p",
    "type_id": "preset.p",
    "nodes": {"x": {"type": "test.add"}},
    "edges": [],
    "inputs": {"a": ["x", "a"]},
    "outputs": {"y": ["x", "out"]},
    "params": {"k": ["x", "k"]},
}


@settings(max_examples=800, deadline=2000)
@given(path=st.lists(st.integers(min_value=0, max_value=50), min_size=1, max_size=4), value=json_values)
def test_mutated_presets_load_or_fail_with_our_error(path, value):
    try:
        add_preset(_registry(), _mutate(PRESET, path, value), "fuzz.hgpreset")
    except HairgraphError:
        pass


def _tree(root):
    """Every file and folder under ``root`` with its size, mtime and content."""
    out = {}
    for dirpath, dirs, files in os.walk(root):
        for name in dirs + files:
            p = os.path.join(dirpath, name)
            st = os.stat(p)
            content = open(p, "rb").read() if name in files else None
            out[os.path.relpath(p, root)] = (st.st_size if content is not None else None, st.st_mtime_ns, content)
    return out


def test_fuzzed_loads_change_no_file_and_write_nothing(tmp_path, monkeypatch):
    # the loader is pure: hostile graph files, read from a folder with presets and data
    # beside them, leave that folder, the working folder and the cache folder as they were
    from hairgraph.fileformat import load

    graphs, work = tmp_path / "graphs", tmp_path / "work"
    (graphs / "presets").mkdir(parents=True)
    (graphs / "presets" / "p.hgpreset").write_text(json.dumps(PRESET))
    (graphs / "data.txt").write_text("data")
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setenv("HAIRGRAPH_CACHE_DIR", str(tmp_path / "cache"))
    doc = json.loads(json.dumps(VALID))
    doc["nodes"]["r"] = {"type": "test.read", "params": {"path": "data.txt"}}
    doc["nodes"]["p"] = {"type": "preset.p", "params": {"k": 2.0}}
    values = ["../../x", "/tmp/x", "r.txt", "data.txt", None, 3.0, {"k": "../y"}]
    files = []
    for i in range(200):
        p = graphs / f"f{i}.hgraph"
        p.write_text(json.dumps(_mutate(doc, [i % 5, i, i // 5], values[i % len(values)])))
        files.append(p)
    before = _tree(tmp_path)
    loaded = 0
    for p in files:
        try:
            load(p, _registry())
            loaded += 1
        except HairgraphError:
            pass
    assert 0 < loaded < len(files)  # both kinds of file were met
    assert _tree(tmp_path) == before


SAVER = textwrap.dedent(
    """
    import sys
    from hairgraph.fileformat import save
    from hairgraph.graph import Graph
    from hairgraph.registry import Registry
    from tests.support import counting_pack
    r = Registry()
    for c in counting_pack.node_classes():
        r.register(c)
    g = Graph(r)
    for i in range(400):
        g.add("test.source", f"n{i}", value=0.0)
    i = 0
    print("ready", flush=True)
    while True:
        i += 1
        for n in range(400):
            g.set(f"n{n}.value", float(i))
        save(g, sys.argv[1])
    """
)


def _kill_repeatedly(script, args, rounds, check):
    for r in range(rounds):
        p = subprocess.Popen(
            [sys.executable, "-c", script, *args], cwd=ROOT, env=cli_env(), stdout=subprocess.PIPE, text=True
        )
        assert p.stdout.readline().strip() == "ready"
        time.sleep(0.05 + 0.37 * ((r * 7) % 11) / 11)
        p.send_signal(signal.SIGKILL)
        p.wait()
        check()


def test_sigkill_while_saving_leaves_a_whole_file(tmp_path):
    target = tmp_path / "g.hgraph"

    def check():
        if target.exists():
            doc = json.loads(target.read_text())
            values = {n["params"]["value"] for n in doc["nodes"].values()}
            assert len(values) == 1 and len(doc["nodes"]) == 400  # one whole save, never a mix

    _kill_repeatedly(SAVER, [str(target)], 12, check)
    assert target.exists()


CACHER = textwrap.dedent(
    """
    import sys
    import numpy as np
    from hairgraph.cache import DiskCache
    d = DiskCache(sys.argv[1])
    print("ready", flush=True)
    i = 0
    while True:
        i += 1
        key = f"{i % 50:064x}"
        d.put(key, {"v": np.full(20000, float(i % 50))})
    """
)


def test_sigkill_while_writing_the_cache_never_returns_a_bad_entry(tmp_path):
    from hairgraph.cache import DiskCache

    root = tmp_path / "cache"

    def check():
        d = DiskCache(root)
        for i in range(50):
            v = d.get(f"{i:064x}")
            assert v is None or np.array_equal(v["v"], np.full(20000, float(i)))

    _kill_repeatedly(CACHER, [str(root)], 10, check)
    assert any(DiskCache(root).get(f"{i:064x}") is not None for i in range(50))


def test_two_runs_sharing_one_cache_both_finish(tmp_path):
    g = tmp_path / "g.hgraph"
    doc = json.loads(json.dumps(VALID))
    doc["nodes"]["arr"] = {"type": "test.array", "params": {"n": 200000}}
    doc["nodes"]["sum"] = {"type": "test.sum"}
    doc["edges"] += [["a", "out", "arr", "x"], ["arr", "out", "sum", "arr"]]
    g.write_text(json.dumps(doc))
    env = cli_env(tmp_path, HAIRGRAPH_CACHE_DIR=str(tmp_path / "shared"))
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "hairgraph.cli",
                "run",
                str(g),
                "--out",
                str(tmp_path / f"out{i}"),
                "--json",
                "--quiet",
            ],
            cwd=tmp_path,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    for i in range(2):
        assert (tmp_path / f"out{i}" / "r.txt").read_text() == "3.0"


SKETCH = {
    "format": "hgsketch",
    "version": 1,
    "width": 1280,
    "height": 720,
    "frame": 10,
    "camera": {"position": [0, 0.02, 0.8], "target": [0, 0, 0], "up": [0, 1, 0], "fov_deg": 30},
    "strands": {"bang_c": [[640, 200], [642, 260], [650, 320]], "side_l1": [[560, 220], [520, 300]]},
}
SVG = (
    '<svg xmlns="http://www.w3.org/2000/svg" width="1280" height="720" viewBox="0 0 1280 720">'
    '<metadata id="hgsketch">{"format": "hgsketch", "version": 1, "width": 1280, "height": 720, "frame": 3, '
    '"camera": {"position": [0, 0, 1], "target": [0, 0, 0], "up": [0, 1, 0], "fov_deg": 30}}</metadata>'
    '<g transform="translate(2 3)"><path id="bang_c" d="M 640 200 C 641 230 645 260 650 320 L 655 340"/></g>'
    '<path id="side_l1" d="m 560 220 l -40 80 q 5 5 10 20"/></svg>'
)


def _read_sketch(tmp, name, blob):
    from hairgraph_nodes.sketch.load import read_sketch_file

    p = tmp / name
    p.write_bytes(blob)
    return read_sketch_file(p, name, have_cameras=False)


@settings(max_examples=600, deadline=3000, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=st.lists(st.integers(min_value=0, max_value=50), min_size=1, max_size=4), value=json_values)
def test_mutated_sketch_files_load_or_fail_with_our_error(tmp_path, path, value):
    doc = _mutate(SKETCH, path, value)
    try:
        _read_sketch(tmp_path, "k.sketch.json", json.dumps(doc).encode())
    except HairgraphError:
        pass


@settings(max_examples=600, deadline=3000, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cuts=st.lists(st.tuples(st.integers(0, len(SVG)), st.text(max_size=6)), min_size=1, max_size=4))
def test_mutated_svg_sketches_load_or_fail_with_our_error(tmp_path, cuts):
    text = SVG
    for pos, ins in cuts:
        text = text[:pos] + ins + text[pos + len(ins) :]
    try:
        _read_sketch(tmp_path, "k.svg", text.encode("utf-8", "surrogatepass"))
    except HairgraphError:
        pass


def test_the_unmutated_sketches_load(tmp_path):
    hdr, strands = _read_sketch(tmp_path, "k.sketch.json", json.dumps(SKETCH).encode())
    assert set(strands) == {"bang_c", "side_l1"}
    hdr, strands = _read_sketch(tmp_path, "k.svg", SVG.encode())
    assert set(strands) == {"bang_c", "side_l1"} and hdr["frame"] == 3


SVG_ATTRS = ["width", "height", "viewBox", "d", "transform", "id"]


@settings(max_examples=800, deadline=3000, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    attr=st.sampled_from(SVG_ATTRS),
    value=st.text(alphabet="0123456789.-+eE ,MmLlCcQqZzHhVvAa()translatescalerotatematrix", max_size=24),
)
def test_svg_attribute_values_load_or_fail_with_our_error(tmp_path, attr, value):
    import re
    import warnings

    text = re.sub(rf'{attr}="[^"]*"', f'{attr}="{value}"', SVG, count=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            _read_sketch(tmp_path, "k.svg", text.encode())
        except HairgraphError:
            pass
