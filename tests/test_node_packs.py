"""Third-party node packs register through the ``hairgraph.nodes`` entry-point group,
exactly as the built-in library does; a broken pack is reported, not fatal."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

from tests.conftest import ROOT


def _install_fake_dist(site, name, module_source, entry):
    (site / f"{name}-0.1.dist-info").mkdir(parents=True)
    (site / f"{name}-0.1.dist-info" / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (site / f"{name}-0.1.dist-info" / "entry_points.txt").write_text(f"[hairgraph.nodes]\n{name} = {entry}\n")
    (site / f"{name}_mod.py").write_text(textwrap.dedent(module_source))


def test_an_installed_pack_registers_and_a_broken_one_is_reported(tmp_path):
    site = tmp_path / "site"
    _install_fake_dist(
        site,
        "mypack",
        """
        from hairgraph import Out, Param, node

        @node("mypack.constant", category="MyPack")
        class Constant:
            '''A constant from a third-party pack.'''
            value = Param(3.0)
            out = Out(float)

            def compute(self, *, value):
                return {"out": value}

        def nodes():
            return [Constant]
        """,
        "mypack_mod:nodes",
    )
    _install_fake_dist(site, "brokenpack", "raise RuntimeError('this pack is broken')\n", "brokenpack_mod:nodes")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(ROOT)]))
    env.pop("HAIRGRAPH_NODE_PACKS", None)
    res = subprocess.run(
        [sys.executable, "-m", "hairgraph.cli", "nodes", "--json"],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    types = {t["type"]: t for t in out["nodes"]}
    assert types["mypack.constant"]["source"] == "mypack" and "sim.batch" in types
    assert any("brokenpack" in p and "this pack is broken" in p for p in out["problems"])


def test_node_packs_env_takes_module_function_entries(tmp_path):
    # "module:function" must name the function: ':' is not a list separator here
    (tmp_path / "extra_pack.py").write_text(
        textwrap.dedent(
            """
            from hairgraph import Out, Param, node

            @node("extra.constant", category="Extra")
            class Constant:
                '''A constant.'''
                value = Param(1.0)
                out = Out(float)

                def compute(self, *, value):
                    return {"out": value}

            def my_nodes():
                return [Constant]
            """
        )
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT)]))
    env["HAIRGRAPH_NODE_PACKS"] = "tests.support.counting_pack:node_classes, extra_pack:my_nodes"
    res = subprocess.run(
        [sys.executable, "-m", "hairgraph.cli", "nodes", "--json"],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    types = {t["type"]: t for t in out["nodes"]}
    assert out["problems"] == []
    assert types["extra.constant"]["source"] == "extra_pack:my_nodes" and "test.read" in types
