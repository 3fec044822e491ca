"""export.usd: the file opens with pxr and holds the curves with widths and time samples."""

import numpy as np
import pytest

from hairgraph import EvalContext, NodeInputError
from hairgraph_nodes.common.demo_shot import demo_animation, demo_model
from hairgraph_nodes.export.usd import ExportUsd

pxr = pytest.importorskip("pxr")
NT = ExportUsd.__hairgraph_node__


@pytest.fixture(scope="module")
def scene():
    head, model = demo_model()
    return head, demo_animation(model, 5)


@pytest.mark.parametrize("name", ["hair.usda", "sub/hair.usd"])
def test_round_trip(scene, tmp_path, name):
    from pxr import Usd, UsdGeom

    head, anim = scene
    p = {**NT.default_params(), "path": name}
    assert ExportUsd().compute(anim, head, ctx=EvalContext("usd", out_dir=tmp_path), **p)["files"] == [name]
    assert [f.name for f in (tmp_path / name).parent.iterdir()] == [name.split("/")[-1]]  # no temp files left
    stage = Usd.Stage.Open(str(tmp_path / name))
    assert stage.GetTimeCodesPerSecond() == 24.0 and UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1, 5)
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Root/Hair"))
    k, n = anim.points.shape[1:3]
    counts = list(curves.GetCurveVertexCountsAttr().Get())
    assert counts == [n + 2] * k
    assert curves.GetPointsAttr().GetTimeSamples() == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert curves.GetWidthsAttr().GetNumTimeSamples() == 5
    pts = np.asarray(curves.GetPointsAttr().Get(3.0)).reshape(k, n + 2, 3)
    centre = anim.boundary[2].mean(axis=2)
    assert np.allclose(pts[:, 1:-1], centre, atol=1e-6)
    widths = np.asarray(curves.GetWidthsAttr().Get(3.0))
    assert widths.shape == (k * n,) and widths.max() > 0.01
    assert curves.GetWidthsInterpolation() == UsdGeom.Tokens.varying
    assert UsdGeom.Mesh(stage.GetPrimAtPath("/Root/HeadXform/Head")).GetPointsAttr().Get() is not None


def test_refuses_non_usd_name(scene, tmp_path):
    head, anim = scene
    with pytest.raises(NodeInputError, match=".usd"):
        ExportUsd().compute(
            anim, head, ctx=EvalContext("usd", out_dir=tmp_path), **{**NT.default_params(), "path": "a.txt"}
        )
