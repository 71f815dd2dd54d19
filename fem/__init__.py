"""fem: the continuum far field (scikit-fem, gmsh, meshio). Knows nothing of particles."""
