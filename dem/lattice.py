"""Regular and jittered disc lattices (analytic test cases and benchmark packings)."""
import numpy as np


def hexagonal_lattice(nx, ny, radius, origin=(0.0, 0.0)):
    """Centres of a hexagonal lattice of equal touching discs.

    Parameters
    ----------
    nx, ny : int
        Discs per row and number of rows.
    radius : float
        Disc radius [m]; the lattice spacing is 2 radius.
    origin : (2,) float
        Centre of the first disc [m].

    Returns
    -------
    x : (nx*ny, 2) float
        Centres [m], row by row (odd rows shifted by one radius).
    """
    if nx < 1 or ny < 1:
        raise ValueError(f"nx, ny: need at least one disc per row and one row, got {nx}, {ny}")
    if not radius > 0:
        raise ValueError(f"radius: must be positive, got {radius!r}")
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    xs = 2.0 * radius * i + radius * (j % 2)
    ys = np.sqrt(3.0) * radius * j
    return np.column_stack([xs.ravel(), ys.ravel()]) + np.asarray(origin, float)


def jittered_polydisperse(n, mean_radius=0.01, spread=0.1, jitter=0.02, seed=0):
    """A dense polydisperse stand-in packing: a hexagonal lattice with random radii.

    Radii are drawn uniformly from ``[(1 - spread), 1] * R`` and centres are
    jittered by up to ``jitter * R``, with R the lattice radius, so that
    neighbours are close (bondable at a tolerance of 0.2 r_min) but do not
    overlap much. Rows and columns are chosen near-square. Particles are
    returned in row order, which keeps neighbours close in memory.

    Returns
    -------
    x : (n, 2) float
        Centres [m].
    r : (n,) float
        Radii [m], with mean ``mean_radius``.
    """
    n = int(n)
    if n < 1:
        raise ValueError(f"n: need at least one particle, got {n}")
    rng = np.random.default_rng(seed)
    nx = max(int(np.sqrt(n * np.sqrt(3.0) / 2.0)), 1)
    ny = -(-n // nx)
    big = mean_radius / (1.0 - 0.5 * spread)
    x = hexagonal_lattice(nx, ny, big)[:n]
    x = x + rng.uniform(-jitter * big, jitter * big, size=x.shape)
    r = big * rng.uniform(1.0 - spread, 1.0, size=n)
    return x, r
