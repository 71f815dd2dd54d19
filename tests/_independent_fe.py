"""An independent plane-strain P2 solver (numpy + scipy.sparse), written from the textbook.

Used only by the tests, to check the scikit-fem model on a user's mesh: its
own mid-side node numbering, its own shape functions and quadrature, no
scikit-fem.
"""
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

# 3-point quadrature on the reference triangle, exact for degree 2
_QP = np.array([[1 / 6, 1 / 6], [2 / 3, 1 / 6], [1 / 6, 2 / 3]])
_QW = np.full(3, 1 / 6)


def _shape_gradients(xi, eta):
    """dN/dxi, dN/deta of the 6 P2 shape functions (corners 0-2, mid-sides 01, 12, 20)."""
    l0 = 1 - xi - eta
    dxi = np.array([-(4 * l0 - 1), 4 * xi - 1, 0.0, 4 * (l0 - xi), 4 * eta, -4 * eta])
    deta = np.array([-(4 * l0 - 1), 0.0, 4 * eta - 1, -4 * xi, 4 * xi, 4 * (l0 - eta)])
    return dxi, deta


def _shape(xi, eta):
    l0, l1, l2 = 1 - xi - eta, xi, eta
    return np.array([l0 * (2 * l0 - 1), l1 * (2 * l1 - 1), l2 * (2 * l2 - 1), 4 * l0 * l1, 4 * l1 * l2, 4 * l2 * l0])


def p2_nodes(p, t):
    """Six-node triangles: the corner nodes, then a new node at the middle of each edge."""
    n = len(p)
    edges = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    uniq, inv = np.unique(key[:, 0] * n + key[:, 1], return_inverse=True)
    mid = n + inv.reshape(3, -1).T
    a, b = uniq // n, uniq % n
    nodes = np.vstack([p, 0.5 * (p[a] + p[b])])
    return nodes, np.column_stack([t, mid])


def solve_gravity(p, t, E, nu, rho_g, rollers, fixed):
    """Displacement and corner stresses under self-weight.

    Parameters
    ----------
    p, t : corner nodes (n, 2) and triangles (k, 3)
    rollers : (e, 2) int
        Edges whose nodes (and mid-side nodes) have u_x = 0.
    fixed : (e, 2) int
        Edges whose nodes have u = 0.

    Returns
    -------
    nodes : (N, 2), t6 : (k, 6), u : (N, 2), corner_stress : (k, 3, 3) (sxx, syy, sxy)
    """
    nodes, t6 = p2_nodes(p, t)
    N = len(nodes)
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
    D = np.array([[lam + 2 * mu, lam, 0], [lam, lam + 2 * mu, 0], [0, 0, mu]])
    rows, cols, vals = [], [], []
    f = np.zeros(2 * N)
    for e in range(len(t6)):
        xy = nodes[t6[e]]
        ke = np.zeros((12, 12))
        fe = np.zeros(12)
        for (xi, eta), w in zip(_QP, _QW):
            dxi, deta = _shape_gradients(xi, eta)
            J = np.array([[dxi @ xy[:, 0], deta @ xy[:, 0]], [dxi @ xy[:, 1], deta @ xy[:, 1]]])
            det = np.linalg.det(J)
            inv = np.linalg.inv(J)
            dx = inv[0, 0] * dxi + inv[1, 0] * deta
            dy = inv[0, 1] * dxi + inv[1, 1] * deta
            B = np.zeros((3, 12))
            B[0, 0::2], B[1, 1::2] = dx, dy
            B[2, 0::2], B[2, 1::2] = dy, dx
            ke += w * abs(det) * B.T @ D @ B
            fe[1::2] += -rho_g * w * abs(det) * _shape(xi, eta)
        dof = np.empty(12, np.int64)
        dof[0::2], dof[1::2] = 2 * t6[e], 2 * t6[e] + 1
        rows.append(np.repeat(dof, 12))
        cols.append(np.tile(dof, 12))
        vals.append(ke.ravel())
        np.add.at(f, dof, fe)
    K = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(2 * N, 2 * N))
    mids = {tuple(sorted(map(int, t6[e, [a, b]]))): t6[e, 3 + k] for e in range(len(t6))
            for k, (a, b) in enumerate(((0, 1), (1, 2), (2, 0)))}

    def edge_nodes(edges):
        out = set()
        for a, b in edges:
            out.update((int(a), int(b), int(mids[tuple(sorted((int(a), int(b))))])))
        return np.array(sorted(out), np.int64)

    held = np.concatenate([2 * edge_nodes(rollers), 2 * edge_nodes(fixed), 2 * edge_nodes(fixed) + 1])
    held = np.unique(held)
    free = np.setdiff1d(np.arange(2 * N), held)
    u = np.zeros(2 * N)
    u[free] = spsolve(K[free][:, free].tocsc(), f[free])
    u = u.reshape(N, 2)
    stress = np.zeros((len(t6), 3, 3))
    for e in range(len(t6)):
        xy = nodes[t6[e]]
        for c, (xi, eta) in enumerate(((0, 0), (1, 0), (0, 1))):
            dxi, deta = _shape_gradients(xi, eta)
            J = np.array([[dxi @ xy[:, 0], deta @ xy[:, 0]], [dxi @ xy[:, 1], deta @ xy[:, 1]]])
            inv = np.linalg.inv(J)
            dx = inv[0, 0] * dxi + inv[1, 0] * deta
            dy = inv[0, 1] * dxi + inv[1, 1] * deta
            ue = u[t6[e]]
            eps = np.array([dx @ ue[:, 0], dy @ ue[:, 1], dy @ ue[:, 0] + dx @ ue[:, 1]])
            stress[e, c] = D @ eps
    return nodes, t6, u, stress
