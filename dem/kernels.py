"""Numba kernels of one explicit time step, and their pure-numpy references.

One step of the central-difference scheme, for state x_n, v_{n-1/2}:

1. :func:`pair_forces` -- for every pair, in parallel over pairs: the
   normal and incremental tangential springs (u_t += v_t dt along the current
   tangent), contact damping, bond breakage and Coulomb sliding.
   Writes ``fpair[k] = (fx, fy, T_i, T_j)``: the force on ``pi[k]`` from
   ``pj[k]`` and the torques on both ends.
2. :func:`integrate` -- for every particle, in parallel over particles: the
   particle gathers its own pairs in a fixed order (so sums, and results, are
   bit-identical for any number of threads), adds external and body forces,
   non-viscous damping, boundary conditions and reactions, and advances
   v_{n+1/2}, x_{n+1}.

Conventions: n = (x_j - x_i)/|x_j - x_i|, t = (-n_y, n_x); tension positive;
contact point at distance a_i = r_i + gap/2 from i along n.
"""
import numba
import numpy as np
from numba import prange

CONTACT, BONDED, BROKEN = 0, 1, 2


@numba.njit(cache=True, parallel=True)
def pair_forces(x, v, w, r, pi, pj, g0, ut, state, sm, cfn, cft, kn, kt, mu, sn, ss, dt, fpair):
    """Contact and bond forces of all pairs; updates ``ut`` and ``state`` in place.

    ``ut`` grows by v_t dt, the tangential part of the displacement increment
    that brought the particles to x_n (dt = 0 for the first step from a given
    state, which no increment led to).

    Parameters
    ----------
    x, v : (n, 2) float
        Positions x_n [m] and velocities v_{n-1/2} [m/s].
    w, r : (n,) float
        Angular velocities [rad/s] and radii [m].
    pi, pj : (p,) int64
        Pair ends.
    g0, ut : (p,) float
        Stored gap [m] and tangential spring displacement [m] (updated).
    state : (p,) int8
        CONTACT / BONDED / BROKEN (bonds that break are set to BROKEN).
    sm : (p,) float
        sqrt(m_i m_j / (m_i + m_j)) [sqrt(kg/m)]; the damping coefficients are
        c_n = cfn sm, c_t = cft sm.
    cfn, cft : float
        2 xi_n sqrt(k_n) and 2 xi_t sqrt(k_t).
    kn, kt, mu, sn, ss, dt : float
        Stiffnesses [N/m^2], friction coefficient, bond tensile and shear
        strengths [N/m], time step [s].
    fpair : (p, 4) float
        Output: force on i from j (fx, fy) [N/m], torques T_i, T_j [N].
    """
    for k in prange(pi.shape[0]):
        i = pi[k]
        j = pj[k]
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        d = np.sqrt(dx * dx + dy * dy)
        inv = 1.0 / d
        nx = dx * inv
        ny = dy * inv
        gap = d - r[i] - r[j]
        un = gap - g0[k]
        ai = r[i] + 0.5 * gap
        aj = r[j] + 0.5 * gap
        dvx = v[j, 0] - v[i, 0]
        dvy = v[j, 1] - v[i, 1]
        vn = dvx * nx + dvy * ny
        vt = -dvx * ny + dvy * nx - w[j] * aj - w[i] * ai
        s = state[k]
        fn = 0.0
        ft = 0.0
        engaged = False
        if s == BONDED:
            u = ut[k] + vt * dt
            fn = kn * un
            ft = kt * u
            if fn > sn or abs(ft) > ss:
                s = BROKEN
                state[k] = BROKEN
            else:
                ut[k] = u
                engaged = True
        if s != BONDED:
            if un < 0.0:
                u = ut[k] + vt * dt
                fn = kn * un
                ft = kt * u
                cap = -mu * fn
                if abs(ft) > cap:
                    ft = cap if ft > 0.0 else -cap
                    u = ft / kt if kt > 0.0 else 0.0
                ut[k] = u
                engaged = True
            else:
                ut[k] = 0.0
                fn = 0.0
                ft = 0.0
        if engaged:
            fn += cfn * sm[k] * vn
            ft += cft * sm[k] * vt
        fpair[k, 0] = fn * nx - ft * ny
        fpair[k, 1] = fn * ny + ft * nx
        fpair[k, 2] = ai * ft
        fpair[k, 3] = aj * ft


@numba.njit(cache=True, parallel=True)
def integrate(x, v, w, theta, mass, inertia, fpair, ptr, ent, f_ext, t_ext, gx, gy,
              kinematic, v_pre, rot_fixed, alpha_t, alpha_r, dt,
              force, torque, reaction, reaction_m, x_ref, half_skin2, store, has_ext):
    """Gather pair forces per particle, damp, apply constraints, advance one step.

    Parameters
    ----------
    ptr, ent : (n+1,), (2p,) int64
        CSR of each particle's pairs: entries ``ent[ptr[p]:ptr[p+1]]`` are
        ``2 k`` (p is ``pi[k]``) or ``2 k + 1`` (p is ``pj[k]``), ascending.
    gx, gy : float
        Body acceleration [m/s^2].
    alpha_t, alpha_r : float
        Non-viscous damping factors (translation, rotation).
    force, torque : (n, 2), (n,) float
        Output when ``store``: resultant force and torque (contacts +
        external + body), before damping (written only on the steps the
        monitors read, to save memory traffic).
    reaction, reaction_m : (n, 2), (n,) float
        Output for constrained particles: force and moment exerted by the
        constraint (zero elsewhere).
    x_ref : (n, 2) float
        Positions at the last neighbour-list build.
    half_skin2 : float
        Squared half skin [m^2].
    store : bool
        Write ``force`` and ``torque``.
    has_ext : bool
        False when ``f_ext`` and ``t_ext`` are all zero (they are not read).

    Returns
    -------
    int
        Number of particles that moved more than half the skin since the last
        build (a rebuild is due when positive).
    """
    moved = 0
    for p in prange(x.shape[0]):
        fx = 0.0
        fy = 0.0
        tq = 0.0
        for e in range(ptr[p], ptr[p + 1]):
            c = ent[e]
            k = c >> 1
            if c & 1:
                fx -= fpair[k, 0]
                fy -= fpair[k, 1]
                tq += fpair[k, 3]
            else:
                fx += fpair[k, 0]
                fy += fpair[k, 1]
                tq += fpair[k, 2]
        m = mass[p]
        fx += m * gx
        fy += m * gy
        if has_ext:
            fx += f_ext[p, 0]
            fy += f_ext[p, 1]
            tq += t_ext[p]
        if store:
            force[p, 0] = fx
            force[p, 1] = fy
            torque[p] = tq
        if kinematic[p]:
            reaction[p, 0] = m * (v_pre[p, 0] - v[p, 0]) / dt - fx
            reaction[p, 1] = m * (v_pre[p, 1] - v[p, 1]) / dt - fy
            v[p, 0] = v_pre[p, 0]
            v[p, 1] = v_pre[p, 1]
        else:
            vx = v[p, 0]
            vy = v[p, 1]
            sp = np.sqrt(vx * vx + vy * vy)
            if sp > 0.0 and alpha_t > 0.0:
                fa = alpha_t * np.sqrt(fx * fx + fy * fy) / sp
                fx -= fa * vx
                fy -= fa * vy
            v[p, 0] = vx + dt * fx / m
            v[p, 1] = vy + dt * fy / m
        if rot_fixed[p]:
            reaction_m[p] = -inertia[p] * w[p] / dt - tq
            w[p] = 0.0
        else:
            om = w[p]
            if om != 0.0 and alpha_r > 0.0:
                tq -= alpha_r * abs(tq) * (1.0 if om > 0.0 else -1.0)
            w[p] = om + dt * tq / inertia[p]
        x[p, 0] += dt * v[p, 0]
        x[p, 1] += dt * v[p, 1]
        theta[p] += dt * w[p]
        ddx = x[p, 0] - x_ref[p, 0]
        ddy = x[p, 1] - x_ref[p, 1]
        if ddx * ddx + ddy * ddy > half_skin2:
            moved += 1
    return moved


@numba.njit(cache=True)
def run_steps(nsteps, x, v, w, theta, r, mass, inertia, pi, pj, g0, ut, state, sm, cfn, cft,
              kn, kt, mu, sn, ss, dt, fpair, ptr, ent, f_ext, t_ext, gx, gy,
              kinematic, v_pre, rot_fixed, alpha_t, alpha_r,
              force, torque, reaction, reaction_m, x_ref, half_skin2, moved_before, has_ext):
    """Up to ``nsteps`` steps in one call; stops early when a neighbour rebuild is due.

    ``moved_before`` is False when x is a given state rather than the result
    of a step (then the first step adds no tangential increment). Resultant
    forces are stored on the last step only (what the monitors read).
    Returns the number of steps done.
    """
    for s in range(nsteps):
        inc = dt if (s > 0 or moved_before) else 0.0
        pair_forces(x, v, w, r, pi, pj, g0, ut, state, sm, cfn, cft, kn, kt, mu, sn, ss, inc, fpair)
        moved = integrate(x, v, w, theta, mass, inertia, fpair, ptr, ent, f_ext, t_ext, gx, gy,
                          kinematic, v_pre, rot_fixed, alpha_t, alpha_r, dt,
                          force, torque, reaction, reaction_m, x_ref, half_skin2, s == nsteps - 1,
                          has_ext)
        if moved > 0:
            return s + 1
    return nsteps


# ---------------------------------------------------------------------------
# pure-numpy references (used by the tests; same arithmetic, vectorised)
# ---------------------------------------------------------------------------

def pair_forces_reference(x, v, w, r, pi, pj, g0, ut, state, sm, cfn, cft, kn, kt, mu, sn, ss, dt, fpair):
    """Vectorised numpy version of :func:`pair_forces` (same in-place updates)."""
    dxy = x[pj] - x[pi]
    d = np.sqrt(dxy[:, 0] * dxy[:, 0] + dxy[:, 1] * dxy[:, 1])
    n = dxy * (1.0 / d)[:, None]
    gap = d - r[pi] - r[pj]
    un = gap - g0
    ai = r[pi] + 0.5 * gap
    aj = r[pj] + 0.5 * gap
    dv = v[pj] - v[pi]
    vn = dv[:, 0] * n[:, 0] + dv[:, 1] * n[:, 1]
    vt = -dv[:, 0] * n[:, 1] + dv[:, 1] * n[:, 0] - w[pj] * aj - w[pi] * ai
    bonded = state == BONDED
    u = ut + vt * dt
    fn = kn * un
    ft = kt * u
    breaks = bonded & ((fn > sn) | (np.abs(ft) > ss))
    state[breaks] = BROKEN
    bonded &= ~breaks
    touching = ~bonded & (un < 0.0)
    cap = -mu * fn
    slide = touching & (np.abs(ft) > cap)
    ft = np.where(slide, np.sign(ft) * cap, ft)
    u = np.where(slide, ft / kt if kt > 0 else 0.0, u)
    engaged = bonded | touching
    ut[:] = np.where(engaged, u, 0.0)
    fn = np.where(engaged, fn + cfn * sm * vn, 0.0)
    ft = np.where(engaged, ft + cft * sm * vt, 0.0)
    fpair[:, 0] = fn * n[:, 0] - ft * n[:, 1]
    fpair[:, 1] = fn * n[:, 1] + ft * n[:, 0]
    fpair[:, 2] = ai * ft
    fpair[:, 3] = aj * ft


def integrate_reference(x, v, w, theta, mass, inertia, fpair, pi, pj, f_ext, t_ext, gx, gy,
                        kinematic, v_pre, rot_fixed, alpha_t, alpha_r, dt,
                        force, torque, reaction, reaction_m):
    """Vectorised numpy version of :func:`integrate` (scatter with np.add.at)."""
    n = len(mass)
    f = np.zeros((n, 2))
    t = np.zeros(n)
    np.add.at(f, pi, fpair[:, :2])
    np.add.at(f, pj, -fpair[:, :2])
    np.add.at(t, pi, fpair[:, 2])
    np.add.at(t, pj, fpair[:, 3])
    f += f_ext + mass[:, None] * np.array([gx, gy])
    t += t_ext
    force[:] = f
    torque[:] = t
    kin = kinematic
    reaction[kin] = mass[kin, None] * (v_pre[kin] - v[kin]) / dt - f[kin]
    sp = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])
    fmag = np.sqrt(f[:, 0] * f[:, 0] + f[:, 1] * f[:, 1])
    fa = np.where(sp > 0, alpha_t * fmag / np.where(sp > 0, sp, 1.0), 0.0)
    fd = f - fa[:, None] * v
    v[~kin] = v[~kin] + dt * fd[~kin] / mass[~kin, None]
    v[kin] = v_pre[kin]
    rf = rot_fixed
    reaction_m[rf] = -inertia[rf] * w[rf] / dt - t[rf]
    td = t - alpha_r * np.abs(t) * np.sign(w)
    w[~rf] = w[~rf] + dt * td[~rf] / inertia[~rf]
    w[rf] = 0.0
    x += dt * v
    theta += dt * w
