"""Throughput of the full explicit step on bonded dense polydisperse packings."""
import time

import numba
import numpy as np

from .assembly import Assembly
from .bonds import bond
from .lattice import jittered_polydisperse
from .law import ContactLaw, Damping
from .solver import ExplicitSolver


def bench_dem(n, steps=None, threads=None, repeat=3, seed=0):
    """Time ``steps`` full steps of an n-disc bonded packing.

    The full step: pair forces, damping, integration, neighbour-list
    bookkeeping (displacement check, rebuilds when due) and the monitors
    (stability check every 100 steps). The packing is the jittered
    polydisperse lattice of :func:`dem.lattice.jittered_polydisperse`, bonded
    at 0.2 r_min, with random small velocities so that every branch runs.

    Parameters
    ----------
    n : int
        Number of discs.
    steps : int, optional
        Steps timed (default: about 3e7 particle-steps, at least 200).
    threads : int, optional
        numba threads (default: numba's current setting).
    repeat : int
        Timed repetitions; the fastest is reported (the least disturbed by
        other load on a shared machine).
    seed : int
        Packing seed.

    Returns
    -------
    dict
        ``bench, particles, bonds, steps, seconds, bond_updates_per_s,
        particle_steps_per_s, threads``.
    """
    if threads is not None:
        numba.set_num_threads(int(threads))
    steps = int(steps) if steps else max(200, int(3e7 / n))
    x, r = jittered_polydisperse(n, 0.01, seed=seed)
    a = Assembly.from_discs(x, r, 2700.0, gravity=(0.0, -9.81))
    n_bonds = bond(a, 0.2 * r.min())
    a.fix(a.x[:, 1] < a.x[:, 1].min() + 0.5 * r.mean())
    s = ExplicitSolver(a, ContactLaw(1e10, 2.5e9), Damping(0.4, 0.4, 0.8, 0.8))
    a.v[:] = np.random.default_rng(seed).normal(0.0, 1e-4, a.v.shape)
    s.run(min(100, steps))                      # warm-up: compilation, caches
    seconds = float("inf")
    for _ in range(max(int(repeat), 1)):
        t0 = time.perf_counter()
        s.run(steps, monitor_every=100)
        seconds = min(seconds, time.perf_counter() - t0)
    return {"bench": "dem", "particles": int(n), "bonds": int(n_bonds), "steps": steps,
            "seconds": float(f"{seconds:.6g}"), "bond_updates_per_s": float(f"{n_bonds * steps / seconds:.4g}"),
            "particle_steps_per_s": float(f"{n * steps / seconds:.4g}"),
            "threads": int(numba.get_num_threads())}
