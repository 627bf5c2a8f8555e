"""Tests of pipeline.usd.tetprim: reading a UsdGeom.TetMesh prim."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, Vt

from pipeline.errors import InputError
from pipeline.usd import read_tet_mesh_prim


def test_read_tet_mesh_prim(tmp_path):
    if not hasattr(UsdGeom, "TetMesh"):
        pytest.skip("this usd-core has no UsdGeom.TetMesh")
    path = tmp_path / "tets.usda"
    stage = Usd.Stage.CreateNew(str(path))
    xf = UsdGeom.Xform.Define(stage, "/Sim")
    xf.AddTranslateOp().Set(Gf.Vec3d(0, 0, 5))
    tm = UsdGeom.TetMesh.Define(stage, "/Sim/Tets")
    X = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    T = np.array([[0, 1, 2, 3], [1, 2, 3, 4]])
    tm.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(X.astype(np.float32)))
    tm.GetTetVertexIndicesAttr().Set(Vt.Vec4iArray([Gf.Vec4i(*map(int, t)) for t in T]))
    UsdGeom.Mesh.Define(stage, "/Sim/Surface")
    stage.GetRootLayer().Save()

    Xw, Tw = read_tet_mesh_prim(path, "/Sim/Tets")
    np.testing.assert_allclose(Xw, X + [0, 0, 5])
    np.testing.assert_array_equal(Tw, T)
    Xl, _ = read_tet_mesh_prim(path, "/Sim/Tets", world=False)
    np.testing.assert_allclose(Xl, X)
    with pytest.raises(InputError, match=r"tets.usda: /Sim/Nope: no such prim"):
        read_tet_mesh_prim(path, "/Sim/Nope")
    with pytest.raises(InputError, match=r"tets.usda: /Sim/Surface: .*not a TetMesh"):
        read_tet_mesh_prim(path, "/Sim/Surface")
