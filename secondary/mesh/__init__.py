"""Mesh operators shared by ``secondary``, ``rigs`` and ``pipeline`` (numpy and scipy only).

One module per operator, each on plain arrays ``X (n, 3)`` and ``T (t, 4)`` or
``F (f, 3)``, so that every package computes them the same way:

- :mod:`.volumes`: signed volumes, orientation, degenerate tets.
- :mod:`.tolerances`: the one relative tolerance for degenerate elements.
- :mod:`.gradients`: shape-function gradients and the deformation-gradient operator.
- :mod:`.laplacian`: cotangent Laplacians of tets and triangles, the edge graph Laplacian.
- :mod:`.masses`: lumped and consistent vertex masses (volumes, areas).
- :mod:`.boundary`: boundary faces and vertices of a tet mesh.
- :mod:`.triangles`: triangle areas and edges.
- :mod:`.box`: a box of cubes split into tets (generated scenes).

This package imports nothing from the rest of the project.
"""

from .box import box_tets
from .boundary import boundary_faces, boundary_vertices
from .gradients import (deformation_gradient_operator, deformation_gradients,
                        edge_matrix_inverses, shape_gradients)
from .laplacian import edge_graph_laplacian, tet_laplacian, triangle_laplacian
from .masses import tet_consistent_mass, tet_vertex_masses, triangle_vertex_masses
from .tolerances import DEGENERATE_RTOL, degenerate_threshold
from .triangles import TriangleEdges, degenerate_triangles, triangle_areas, triangle_edges
from .volumes import (degenerate_tets, nonpositive_tets, orient_tets, orient_to_majority,
                      signed_volumes)

__all__ = [
    "signed_volumes", "degenerate_tets", "nonpositive_tets", "orient_tets",
    "orient_to_majority", "DEGENERATE_RTOL", "degenerate_threshold",
    "edge_matrix_inverses", "shape_gradients", "deformation_gradients",
    "deformation_gradient_operator",
    "tet_laplacian", "triangle_laplacian", "edge_graph_laplacian",
    "tet_vertex_masses", "tet_consistent_mass", "triangle_vertex_masses",
    "boundary_faces", "boundary_vertices",
    "triangle_areas", "degenerate_triangles", "TriangleEdges",
    "triangle_edges", "box_tets",
]
