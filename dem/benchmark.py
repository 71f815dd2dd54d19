"""Throughput of the full explicit step on bonded dense polydisperse packings."""
import time

import numba
import numpy as np

from .assembly import Assembly
from .neighbours import bond
from .lattice import jittered_polydisperse
from .law import ContactLaw, Damping
from .masters import Masters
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


def bench_coupling(n, edge=15.0, steps=None, repeat=3, seed=0):
    """The cost of master nodes per step: the same packing with its rim held, then driven by masters.

    The rim discs (within 1.5 r_max of the bounding box) are slaves of master
    nodes spaced ``edge`` mean radii along the rim, two per edge (as P2
    interface nodes), each slave weighted linearly between its two nearest
    nodes along the rim; the masters carry a dense symmetric positive
    definite stiffness (a condensed far field's shape). Both runs take the
    same steps of :func:`bench_dem`'s packing, without gravity and with the
    same small random velocities (so that neither run rebuilds its
    neighbour list more than the other: the difference is the masters' work).

    Returns
    -------
    dict
        ``bench, particles, slaves, masters, steps, seconds_held, seconds_coupled,
        coupling_fraction`` (the extra time of the coupled step over the held one).
    """
    steps = int(steps) if steps else max(200, int(3e7 / n))
    x, r = jittered_polydisperse(n, 0.01, seed=seed)
    lo, hi = x.min(axis=0), x.max(axis=0)
    rim = np.flatnonzero(np.any((x < lo + 1.5 * r.max()) | (x > hi - 1.5 * r.max()), axis=1))
    s = _rim_parameter(x[rim], lo, hi)
    length = 2.0 * float(np.sum(hi - lo))
    k = max(int(round(2.0 * length / (edge * r.mean()))), 4)
    pos = s / length * k
    left = np.floor(pos).astype(np.int64) % k
    t = pos - np.floor(pos)
    rng = np.random.default_rng(seed)
    g = rng.standard_normal((2 * k, 2 * k))
    stiffness = 1e10 * (g @ g.T / (2 * k) + np.eye(2 * k))
    solvers = {case: _coupling_case(case, x, r, rim, left, t, k, stiffness, seed) for case in ("held", "coupled")}
    for solver in solvers.values():
        solver.run(min(100, steps))                 # warm-up: compilation, caches
    seconds = {case: float("inf") for case in solvers}
    for _ in range(max(int(repeat), 1)):           # interleaved, so that a slow spell of the machine hits both
        for case, solver in solvers.items():
            t0 = time.perf_counter()
            solver.run(steps, monitor_every=100)
            seconds[case] = min(seconds[case], time.perf_counter() - t0)
    return {"bench": "coupling", "particles": int(n), "slaves": int(len(rim)), "masters": int(k), "steps": steps,
            "seconds_held": float(f"{seconds['held']:.6g}"), "seconds_coupled": float(f"{seconds['coupled']:.6g}"),
            "coupling_fraction": float(f"{seconds['coupled'] / seconds['held'] - 1.0:.4g}"),
            "threads": int(numba.get_num_threads())}


def _coupling_case(case, x, r, rim, left, t, k, stiffness, seed):
    """The solver of one case of :func:`bench_coupling`: the rim held, or driven by the masters."""
    n = len(r)
    a = Assembly.from_discs(x, r, 2700.0)
    bond(a, 0.2 * r.min())
    masters = None
    if case == "held":
        a.fix(np.isin(np.arange(n), rim))
    else:
        mass = np.bincount(np.concatenate([left, (left + 1) % k]),
                           np.concatenate([(1 - t) * a.mass[rim], t * a.mass[rim]]), minlength=k)
        masters = Masters(rim, np.column_stack([left, (left + 1) % k]), np.column_stack([1 - t, t]),
                          stiffness, np.zeros((k, 2)), np.maximum(mass, a.mass.min()))
    solver = ExplicitSolver(a, ContactLaw(1e10, 2.5e9), Damping(0.4, 0.4, 0.8, 0.8), masters=masters, dt=None)
    a.v[:] = np.random.default_rng(seed).normal(0.0, 1e-6, a.v.shape)   # the same small motion in both
    return solver


def _rim_parameter(p, lo, hi):
    """Arc length [m] of points near a box's rim, counter-clockwise from its lower left corner."""
    w, h = hi - lo
    u = (p - lo) / (hi - lo)
    d = np.column_stack([u[:, 1], 1 - u[:, 0], 1 - u[:, 1], u[:, 0]])   # bottom, right, top, left
    side = np.argmin(d, axis=1)
    along = np.choose(side, [(p[:, 0] - lo[0]), w + (p[:, 1] - lo[1]), w + h + (hi[0] - p[:, 0]),
                             2 * w + h + (hi[1] - p[:, 1])])
    return along
