"""The layout a newcomer can follow from a type id: node type ``FAMILY.NAME`` is the module
``hairgraph_nodes.FAMILY.NAME`` (``nodes/FAMILY/NAME.py``), listed in its family's
``NODE_MODULES``, and its tests are ``tests/nodes/FAMILY/test_NAME.py``; every other test
file there is named after a module it tests. A family listing a module that is missing or
holds no node is a clear error."""

from __future__ import annotations

import importlib
import itertools
import pkgutil

import pytest

import hairgraph_nodes
from hairgraph.schema import NODE_ATTR
from hairgraph_nodes import NodeLibraryError, family_node_classes
from tests.conftest import ROOT

TESTS = ROOT / "tests" / "nodes"
NODES = ROOT / "nodes"
TYPES = {getattr(cls, NODE_ATTR).type_id: cls for cls in hairgraph_nodes.node_classes()}
FAMILIES = sorted(m.name for m in pkgutil.iter_modules(hairgraph_nodes.__path__) if m.ispkg)
_FAKE = itertools.count()  # a fresh package name per fake family (imports are cached by name)


def test_the_builtin_types_are_all_found():
    assert len(TYPES) == 20 and "sim.batch" in TYPES and "render.toon" in TYPES


@pytest.mark.parametrize("type_id", sorted(TYPES))
def test_a_type_id_names_its_module_and_its_test_file(type_id):
    family, name = type_id.split(".")
    cls = TYPES[type_id]
    module = importlib.import_module(f"hairgraph_nodes.{family}.{name}")
    assert cls.__module__ == module.__name__ and vars(module)[cls.__name__] is cls
    assert (NODES / family / f"{name}.py").is_file()
    assert name in importlib.import_module(f"hairgraph_nodes.{family}").NODE_MODULES
    assert (TESTS / family / f"test_{name}.py").is_file(), f"{type_id}: no tests/nodes/{family}/test_{name}.py"


@pytest.mark.parametrize("family", FAMILIES)
def test_node_modules_list_exactly_the_familys_nodes(family):
    """Nothing outside NODE_MODULES declares a node (it would never be registered), and
    each listed module declares one node type, named after it."""
    package = importlib.import_module(f"hairgraph_nodes.{family}")
    listed = set(package.NODE_MODULES)
    assert listed == {t.split(".")[1] for t in TYPES if t.split(".")[0] == family}
    for mod in pkgutil.iter_modules(package.__path__):
        if mod.ispkg or mod.name in listed:
            continue
        module = importlib.import_module(f"{package.__name__}.{mod.name}")
        nodes = [v for v in vars(module).values() if isinstance(v, type) and NODE_ATTR in vars(v)]
        assert not nodes, f"{module.__name__} declares {nodes} but {family}.NODE_MODULES does not list it"


@pytest.mark.parametrize("family", FAMILIES)
def test_other_test_files_are_named_after_the_modules_they_test(family):
    if not (TESTS / family).is_dir():
        assert family == "common" or not importlib.import_module(f"hairgraph_nodes.{family}").NODE_MODULES
        return
    assert (TESTS / family / "__init__.py").is_file()
    modules = {p.stem.lstrip("_") for p in (NODES / family).glob("*.py")} - {"init__"}
    for test_file in (TESTS / family).glob("test_*.py"):
        assert test_file.stem[len("test_") :] in modules, (
            f"{test_file.relative_to(ROOT)} names no module of nodes/{family}/"
        )


def _family(tmp_path, monkeypatch, modules, files):
    """A fresh family package in tmp_path listing ``modules``, with ``files`` {stem: source}."""
    name = f"hg_fam_{next(_FAKE)}"
    pkg = tmp_path / name
    pkg.mkdir()
    (pkg / "__init__.py").write_text("" if modules is None else f"NODE_MODULES = {modules!r}\n")
    for stem, source in files.items():
        (pkg / f"{stem}.py").write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    return importlib.import_module(name)


NODE_SOURCE = """
from hairgraph import Out, node


@node("fam.thing")
class Thing:
    out = Out(float)

    def compute(self):
        return {"out": 1.0}
"""


def test_a_listed_family_gives_its_node_classes(tmp_path, monkeypatch):
    fam = _family(tmp_path, monkeypatch, ("thing",), {"thing": NODE_SOURCE, "helper": "X = 1\n"})
    assert [c.__name__ for c in family_node_classes(fam)] == ["Thing"]


@pytest.mark.parametrize(
    "modules, files, match",
    [
        (("missing",), {}, r"hg_fam_\d+\.NODE_MODULES lists 'missing', but there is no hg_fam_\d+\.missing"),
        (("helper",), {"helper": "X = 1\n"}, r"lists 'helper', but hg_fam_\d+\.helper declares no @node class"),
        (None, {"thing": NODE_SOURCE}, r"hg_fam_\d+: its __init__.py must list its node modules as NODE_MODULES"),
        ("thing", {"thing": NODE_SOURCE}, "must list its node modules as NODE_MODULES = "),
    ],
)
def test_a_family_listing_a_missing_module_or_one_without_a_node_is_a_clear_error(
    tmp_path, monkeypatch, modules, files, match
):
    fam = _family(tmp_path, monkeypatch, modules, files)
    with pytest.raises(NodeLibraryError, match=match):
        family_node_classes(fam)


def test_a_listed_module_whose_own_import_fails_is_not_called_missing(tmp_path, monkeypatch):
    fam = _family(tmp_path, monkeypatch, ("thing",), {"thing": "import no_such_module_here\n"})
    with pytest.raises(ModuleNotFoundError, match="no_such_module_here"):
        family_node_classes(fam)
