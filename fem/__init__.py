"""fem: the continuum far field (scikit-fem, gmsh, meshio). Knows nothing of particles.

``mesh`` reads 2D gmsh meshes with named groups; ``tunnel`` builds the
parametrised tunnel scene; ``elasticity`` solves plane strain (P2); ``zone``
finds the DEM zone's boundary loops and interfaces; ``farfield`` joins them
into :class:`FarField`; ``points`` reads stresses computed by another code;
``locate`` finds the element holding a point.
"""
from .farfield import FarField, trace_shapes
from .locate import OutsideMeshError
from .mesh import FEMesh, MeshError, read_msh, write_msh
from .points import PointStress
from .tunnel import tunnel_mesh, tunnel_outline

__all__ = ["FarField", "FEMesh", "MeshError", "OutsideMeshError", "PointStress", "read_msh", "tunnel_mesh",
           "trace_shapes", "tunnel_outline", "write_msh"]
