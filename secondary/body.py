"""Bodies behind one interface: what the solver needs of a simulated mesh and material.

A body is a sim mesh at rest with an elastic energy, a mass matrix and the share of the
mass of each element (for the "mass" projection of the Hessian). Two kinds exist:

- ``"tet"``: a :class:`~secondary.tetmesh.TetMesh` with a hyperelastic
  :class:`~secondary.materials.Material` (FEM; density in kg/m^3);
- ``"triangle"``: a :class:`~secondary.surface.SurfaceMesh` with a
  :class:`~secondary.springs.MassSpring` material (cloth, ears, capes; areal density in
  kg/m^2; lumped mass only).

:func:`make_body` is the one place that knows them; the solver only uses the
:class:`Body` it returns. Meshes and materials say which kind they are by their
``element_kind``; a new kind is a new entry in ``_BUILDERS``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .elastic import ElasticEnergy
from .mass import consistent_mass, lumped_mass, surface_element_mass, surface_lumped_mass
from .springs import SpringEnergy

__all__ = ["Body", "make_body", "MASS_TYPES"]

#: mass matrices a body may have
MASS_TYPES = ("lumped", "consistent")


@dataclass(frozen=True)
class Body:
    """A simulated body at rest.

    Attributes
    ----------
    mesh : TetMesh or SurfaceMesh
        ``X`` (n, 3) rest positions (m), ``n_vertices``, ``n_dofs`` (3n), ``diameter`` (m),
        ``surface_vertices``.
    elastic : ElasticEnergy or SpringEnergy
        ``energy``, ``gradient``, ``hessian`` on total positions (3n,), ``inverted``,
        ``max_feasible_step``, ``set_reference``.
    M : (3n, 3n) sparse
        Mass matrix, kg.
    element_mass : (e,) float or None
        Each element's share of the lumped mass (kg per vertex of the element); None
        where the mass is not lumped (no "mass" projection then).
    """

    mesh: object
    elastic: object
    M: sp.spmatrix
    element_mass: np.ndarray | None


def _tet_body(mesh, material, density, mass: str) -> Body:
    make_mass = lumped_mass if mass == "lumped" else consistent_mass
    element_mass = (np.broadcast_to(np.asarray(density, float), (mesh.n_tets,))
                    * mesh.volumes / 4.0) if mass == "lumped" else None
    return Body(mesh, ElasticEnergy(mesh, material), make_mass(mesh, density), element_mass)


def _triangle_body(mesh, material, density, mass: str) -> Body:
    if mass != "lumped":
        raise ValueError("surface meshes have a lumped mass only")
    elastic = SpringEnergy(mesh, material.stretch_stiffness, material.bending_stiffness)
    element_mass = surface_element_mass(mesh, density, springs=elastic.springs)
    return Body(mesh, elastic, surface_lumped_mass(mesh, density), element_mass)


_BUILDERS = {"tet": _tet_body, "triangle": _triangle_body}
_MATERIAL_OF = {"tet": "a hyperelastic Material (linear, ARAP, corotated, neo-Hookean)",
                "triangle": "a MassSpring material"}
_MESH_OF = {"tet": "a tet sim mesh (TetMesh)", "triangle": "a surface sim mesh (SurfaceMesh)"}


def make_body(mesh, material, density=1000.0, mass: str = "lumped") -> Body:
    """The body of ``mesh`` made of ``material``.

    Parameters
    ----------
    mesh : TetMesh or SurfaceMesh
        At rest, metres.
    material : Material (tet meshes) or MassSpring (surfaces)
    density : float or (e,) float
        kg/m^3 for a tet mesh, kg/m^2 for a surface; per element or one value.
    mass : str
        ``"lumped"`` or ``"consistent"`` (tet meshes only).

    Raises
    ------
    ValueError
        When the material does not go with the mesh, or the mass type is unknown.
    """
    kind = getattr(mesh, "element_kind", None)
    if kind not in _BUILDERS:
        raise ValueError(f"unknown sim mesh type {type(mesh).__name__}: expected a TetMesh "
                         "or a SurfaceMesh")
    other = getattr(material, "element_kind", None)
    if other != kind:
        goes = f", which goes with {_MESH_OF[other]}" if other in _MESH_OF else ""
        raise ValueError(f"a {type(mesh).__name__} sim mesh needs {_MATERIAL_OF[kind]}, got "
                         f"{type(material).__name__}{goes}")
    if mass not in MASS_TYPES:
        raise ValueError(f"mass must be 'lumped' or 'consistent', got {mass!r}")
    return _BUILDERS[kind](mesh, material, density, mass)
