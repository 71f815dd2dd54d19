"""coupling: the only place where the continuum (fem) and the particles (dem) meet."""
