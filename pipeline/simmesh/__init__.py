"""The simulation tet mesh of a character and the embedding of its render vertices.

One module per job:

- :mod:`.voxel`: the voxel-lattice tet mesh of a render surface (:func:`voxel_tet_mesh`).
- :mod:`.tetfile`, :mod:`.medit`: tet mesh files (:func:`tet_mesh_from_file`,
  :func:`read_medit`).
- :mod:`.tetwild`: the optional fTetWild tetrahedralisation (:func:`tetrahedralize`).
- :mod:`.embedding`: point location and the barycentric embedding of the render
  vertices (:func:`embed`, :class:`Embedding`).
- :mod:`.weight_transfer`: skinning weights carried onto the sim vertices
  (:func:`transfer_weights`, with :func:`.block_cg.block_cg`).
- :mod:`.displacement`: point-cache displacements carried onto the sim vertices
  (:class:`DisplacementTransfer`).
- :mod:`.checks`: the checks of the input arrays and tets (:func:`check_tets`).

The mesh operators themselves (volumes, orientation, Laplacians) are
:mod:`secondary.mesh`'s.

Conventions
-----------
``X`` : (n, 3) float
    Sim vertex positions, in the units of the input surface.
``T`` : (t, 4) int
    Tetrahedra, positively oriented: ``det([x1 - x0, x2 - x0, x3 - x0]) / 6 > 0``.
Dof vectors are vertex-major interleaved xyz (``u.reshape(n, 3)``), as in :mod:`rigs`.
"""

from secondary.mesh import orient_tets, signed_volumes

from .checks import check_tets
from .displacement import DisplacementTransfer
from .embedding import Embedding, embed
from .medit import read_medit
from .tetfile import tet_mesh_from_file
from .tetwild import tetrahedralize
from .voxel import voxel_tet_mesh
from .weight_transfer import WeightTransfer, transfer_weights

__all__ = [
    "Embedding",
    "voxel_tet_mesh",
    "tet_mesh_from_file",
    "read_medit",
    "orient_tets",
    "check_tets",
    "signed_volumes",
    "embed",
    "transfer_weights",
    "WeightTransfer",
    "tetrahedralize",
    "DisplacementTransfer",
]
