"""Bodies behind one interface: the factory builds each kind and refuses mismatches."""

import numpy as np
import pytest

from secondary import ARAP, MassSpring, SurfaceMesh, TetMesh
from secondary.body import make_body
from secondary.elastic import ElasticEnergy
from secondary.springs import SpringEnergy
from tests.conftest import box_tets
from tests.secondary.surface_meshes import grid


def _tets():
    X, T = box_tets(2, 1, 1, size=(0.2, 0.1, 0.1))
    return TetMesh(X, T)


def _sheet():
    """A 1 m x 1 m sheet of 3 x 3 squares in z = 0."""
    return SurfaceMesh(*grid(3, 3))


@pytest.mark.parametrize("mass", ["lumped", "consistent"])
def test_tet_body_mass_is_the_mesh_mass(mass):
    mesh = _tets()
    body = make_body(mesh, ARAP(k=1e4), density=1000.0, mass=mass)
    assert isinstance(body.elastic, ElasticEnergy)
    total = body.M.sum() / 3.0  # each of x, y, z carries the whole mass
    np.testing.assert_allclose(total, 1000.0 * 0.2 * 0.1 * 0.1, rtol=1e-12)
    if mass == "lumped":
        np.testing.assert_allclose(body.element_mass.sum() * 4, total, rtol=1e-12)
    else:
        assert body.element_mass is None


def test_surface_body_has_areal_mass_and_springs():
    mesh = _sheet()
    body = make_body(mesh, MassSpring(stretch_stiffness=50.0), density=0.3)
    assert isinstance(body.elastic, SpringEnergy)
    np.testing.assert_allclose(body.M.sum() / 3.0, 0.3 * 1.0, rtol=1e-12)
    with pytest.raises(ValueError, match="lumped"):
        make_body(mesh, MassSpring(stretch_stiffness=50.0), density=0.3, mass="consistent")


def test_mismatched_material_names_both_kinds():
    with pytest.raises(ValueError, match="MassSpring material"):
        make_body(_sheet(), ARAP(k=1.0))
    with pytest.raises(ValueError, match="surface sim mesh"):
        make_body(_tets(), MassSpring(stretch_stiffness=1.0))
    with pytest.raises(ValueError, match="mass must be"):
        make_body(_tets(), ARAP(k=1.0), mass="diagonal")
    with pytest.raises(ValueError, match="unknown sim mesh"):
        make_body(object(), ARAP(k=1.0))
