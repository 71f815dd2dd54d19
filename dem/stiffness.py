"""Sparse linearised stiffness (and damping) matrices of the pair network.

Three DOFs per disc (u_x, u_y, theta). For a pair with normal n, tangent t
and lever arms a_i, a_j the relative displacements at the contact point are

    d_n = (u_j - u_i) . n,   d_t = (u_j - u_i) . t - a_j theta_j - a_i theta_i,

and the pair adds ``k_n b_n b_n^T + k_t b_t b_t^T`` with b the coefficient
vectors of d_n and d_t over (u_i, theta_i, u_j, theta_j). The same assembly
with the damping coefficients gives the damping matrix.

Lever arms (``lever``): ``"contact"`` -- insitu's law, the springs at the
contact point, ``a = r + gap/2``; ``"midpoint"`` -- the springs at the
middle of the bond, ``a_i = a_j = |x_j - x_i|/2``, as LAMMPS's
``bond_style bpm/rotational`` acts (the two agree for equal radii).
"""
import numpy as np
import scipy.sparse as sp

from .assembly import BONDED


def engaged_pairs(assembly):
    """Mask of pairs that carry force now: intact bonds and touching contacts."""
    a = assembly
    if a.n_pairs == 0:
        return np.zeros(0, bool)
    return (a.state == BONDED) | (a.normal_displacement() < 0.0)


LEVERS = ("contact", "midpoint")


def pair_geometry(x, r, pi, pj, lever="contact"):
    """Unit normals (p, 2), tangents (p, 2) and lever arms a_i, a_j (p,) [m].

    ``lever``: ``"contact"`` (a = r + gap/2) or ``"midpoint"`` (a = d/2).
    """
    if lever not in LEVERS:
        raise ValueError(f"lever: expected one of {LEVERS}, got {lever!r}")
    dxy = x[pj] - x[pi]
    d = np.hypot(dxy[:, 0], dxy[:, 1])
    n = dxy / d[:, None]
    t = np.column_stack([-n[:, 1], n[:, 0]])
    if lever == "midpoint":
        return n, t, 0.5 * d, 0.5 * d
    gap = d - r[pi] - r[pj]
    return n, t, r[pi] + 0.5 * gap, r[pj] + 0.5 * gap


def assemble(x, r, pi, pj, cn, ct, lever="contact"):
    """Assemble ``sum_k cn_k b_n b_n^T + ct_k b_t b_t^T`` as a CSR matrix (3n x 3n).

    Parameters
    ----------
    x, r : (n, 2), (n,) float
        Centres and radii [m].
    pi, pj : (p,) int
        Pairs to include.
    cn, ct : float or (p,) float
        Normal and tangential coefficients (stiffness [N/m^2] or damping).
    lever : str
        ``"contact"`` or ``"midpoint"`` (:func:`pair_geometry`).
    """
    n = len(r)
    p = len(pi)
    nv, tv, ai, aj = pair_geometry(x, r, pi, pj, lever)
    z = np.zeros(p)
    one = np.ones(p)
    bn = np.column_stack([-nv[:, 0], -nv[:, 1], z, nv[:, 0], nv[:, 1], z])
    bt = np.column_stack([-tv[:, 0], -tv[:, 1], -ai, tv[:, 0], tv[:, 1], -aj])
    cn = np.broadcast_to(cn, (p,)) * one
    ct = np.broadcast_to(ct, (p,)) * one
    ke = cn[:, None, None] * bn[:, :, None] * bn[:, None, :] + \
        ct[:, None, None] * bt[:, :, None] * bt[:, None, :]
    dofs = np.column_stack([3 * pi, 3 * pi + 1, 3 * pi + 2, 3 * pj, 3 * pj + 1, 3 * pj + 2])
    rows = np.repeat(dofs, 6, axis=1).ravel()
    cols = np.tile(dofs, (1, 6)).ravel()
    return sp.csr_matrix((ke.ravel(), (rows, cols)), shape=(3 * n, 3 * n))


def mass_vector(assembly):
    """Diagonal of the mass matrix, (3n,): m, m, J per disc."""
    a = assembly
    return np.column_stack([a.mass, a.mass, a.inertia]).ravel()
