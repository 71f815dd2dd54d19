"""The state of a bonded-disc assembly: plain arrays in one object.

Discs are rigid cylinders of unit thickness (2D, plane strain). Every array
is a numpy array owned by :class:`Assembly`; kernels read and write them in
place. Units are SI throughout: m, kg, s, N per metre of thickness.
"""
from dataclasses import dataclass, field

import numpy as np

#: pair states
CONTACT = 0   #: frictional contact that was never bonded (g0 = 0)
BONDED = 1    #: intact bond
BROKEN = 2    #: broken bond, now a frictional contact about its stored g0


@dataclass
class Assembly:
    """Particles, their boundary conditions and their pairs (bonds, contacts).

    Attributes
    ----------
    x : (n, 2) float
        Centre positions [m].
    r : (n,) float
        Radii [m].
    mass, inertia : (n,) float
        Mass [kg/m] and polar moment of inertia [kg m] per metre of thickness.
    v : (n, 2) float
        Velocity [m/s] (at the last half step of the central-difference scheme).
    omega, theta : (n,) float
        Angular velocity [rad/s] and accumulated rotation [rad].
    kinematic : (n,) bool
        Translation prescribed: the particle moves with ``v_prescribed``
        (zero for a fixed particle) whatever the forces.
    v_prescribed : (n, 2) float
        Prescribed velocity of kinematic particles [m/s].
    rot_fixed : (n,) bool
        Rotation held (omega = 0) for these particles.
    f_ext, t_ext : (n, 2), (n,) float
        External force [N/m] and torque [N m/m] per particle.
    gravity : (2,) float
        Body acceleration [m/s^2], e.g. ``(0, -9.81)``; each particle carries
        ``mass * gravity``.
    pi, pj : (p,) int64
        Pair (bond or contact) end particles, ``pi < pj``, sorted by (pi, pj).
    g0 : (p,) float
        Gap stored when the pair was created [m]; zero force at this gap.
    ut : (p,) float
        Incremental tangential spring displacement [m] along the current
        tangent ``t = rot90(n)``, ``n`` from i to j (stored as a scalar in 2D,
        which is the old tangential vector rotated into the present contact
        plane).
    state : (p,) int8
        ``CONTACT``, ``BONDED`` or ``BROKEN``.
    force, reaction, reaction_moment : arrays written by the solver
        Resultant of contact, external and body forces per particle (before
        damping) [N/m]; reaction force and moment that the constraint exerts
        on kinematic / rotation-fixed particles [N/m, N m/m].
    time : float
        Simulated time [s].
    """

    x: np.ndarray
    r: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    theta: np.ndarray
    kinematic: np.ndarray
    v_prescribed: np.ndarray
    rot_fixed: np.ndarray
    f_ext: np.ndarray
    t_ext: np.ndarray
    gravity: np.ndarray
    pi: np.ndarray
    pj: np.ndarray
    g0: np.ndarray
    ut: np.ndarray
    state: np.ndarray
    force: np.ndarray = field(default=None)
    torque: np.ndarray = field(default=None)
    reaction: np.ndarray = field(default=None)
    reaction_moment: np.ndarray = field(default=None)
    time: float = 0.0

    def __post_init__(self):
        n = len(self.r)
        if self.force is None:
            self.force = np.zeros((n, 2))
        if self.torque is None:
            self.torque = np.zeros(n)
        if self.reaction is None:
            self.reaction = np.zeros((n, 2))
        if self.reaction_moment is None:
            self.reaction_moment = np.zeros(n)

    # ------------------------------------------------------------------ build
    @classmethod
    def from_discs(cls, x, r, density, gravity=(0.0, 0.0)):
        """Free, resting discs without pairs.

        Parameters
        ----------
        x : (n, 2) array_like
            Centres [m].
        r : (n,) array_like
            Radii [m], positive.
        density : float or (n,) array_like
            Particle density rho_p [kg/m^3]; mass = rho_p pi r^2 per metre of
            thickness, inertia = mass r^2 / 2.
        gravity : (2,) array_like
            Body acceleration [m/s^2].

        Raises
        ------
        ValueError
            Naming the argument, for non-finite or mismatched input, a
            non-positive radius or density.
        """
        x = np.array(x, dtype=float)
        r = np.array(r, dtype=float)
        if x.ndim != 2 or x.shape[1] != 2:
            raise ValueError(f"x: expected an (n, 2) array of centres, got shape {x.shape}")
        if r.ndim != 1 or len(r) != len(x):
            raise ValueError(f"r: expected {len(x)} radii (one per row of x), got shape {r.shape}")
        if len(r) == 0:
            raise ValueError("x: no particles given")
        _finite("x", x)
        _finite("r", r)
        if np.any(r <= 0):
            k = int(np.argmin(r))
            raise ValueError(f"r: radii must be positive; particle {k} has r = {r[k]!r}")
        rho = np.broadcast_to(np.asarray(density, dtype=float), r.shape).copy()
        _finite("density", rho)
        if np.any(rho <= 0):
            raise ValueError("density: must be positive (it sets the masses)")
        g = np.asarray(gravity, dtype=float)
        if g.shape != (2,):
            raise ValueError(f"gravity: expected 2 components, got shape {g.shape}")
        _finite("gravity", g)
        n = len(r)
        mass = rho * np.pi * r**2
        empty_i = np.zeros(0, dtype=np.int64)
        return cls(
            x=x, r=r, mass=mass, inertia=0.5 * mass * r**2,
            v=np.zeros((n, 2)), omega=np.zeros(n), theta=np.zeros(n),
            kinematic=np.zeros(n, dtype=bool), v_prescribed=np.zeros((n, 2)),
            rot_fixed=np.zeros(n, dtype=bool),
            f_ext=np.zeros((n, 2)), t_ext=np.zeros(n), gravity=g,
            pi=empty_i, pj=empty_i.copy(), g0=np.zeros(0), ut=np.zeros(0),
            state=np.zeros(0, dtype=np.int8),
        )

    @property
    def n(self):
        """Number of particles."""
        return len(self.r)

    @property
    def n_pairs(self):
        """Number of stored pairs (bonds, broken bonds and candidate contacts)."""
        return len(self.pi)

    def normal_displacement(self):
        """u_n = |x_j - x_i| - r_i - r_j - g0 per pair [m] (tension positive)."""
        d = np.linalg.norm(self.x[self.pj] - self.x[self.pi], axis=1)
        return d - self.r[self.pi] - self.r[self.pj] - self.g0

    @property
    def n_bonds(self):
        """Number of intact bonds."""
        return int(np.count_nonzero(self.state == BONDED))

    # ------------------------------------------------------------ subsets
    def copy(self):
        """An independent copy (every array copied)."""
        return Assembly(**{f: (getattr(self, f).copy() if isinstance(getattr(self, f), np.ndarray)
                                else getattr(self, f)) for f in self.__dataclass_fields__})

    def subset(self, keep):
        """The assembly of the particles ``keep`` alone: a new, consistent assembly.

        Particle arrays are taken in ``keep``'s order (a boolean mask keeps the
        index order); the pairs between two kept particles stay, with their
        stored gaps, states and shear springs, their ends renumbered and sorted
        by (pi, pj); constraints, reactions, loads and the time come along.

        Parameters
        ----------
        keep : (n,) bool mask or (k,) int
            The particles to keep (indices: distinct).

        Returns
        -------
        Assembly
        """
        keep = self._ids(keep, "keep")
        if len(np.unique(keep)) != len(keep):
            raise ValueError("keep: particle indices must be distinct")
        new = np.full(self.n, -1, np.int64)
        new[keep] = np.arange(len(keep))
        both = (new[self.pi] >= 0) & (new[self.pj] >= 0)
        pi, pj = new[self.pi[both]], new[self.pj[both]]
        swap = pi > pj                      # keep pi < pj (a reordering may swap ends); the shear spring is
        pi, pj = np.where(swap, pj, pi), np.where(swap, pi, pj)     # the same: n and t = rot90(n) both turn
        ut = self.ut[both]
        order = np.lexsort((pj, pi))
        per_particle = {f: getattr(self, f)[keep].copy() for f in
                        ("x", "r", "mass", "inertia", "v", "omega", "theta", "kinematic", "v_prescribed",
                         "rot_fixed", "f_ext", "t_ext", "force", "torque", "reaction", "reaction_moment")}
        return Assembly(**per_particle, gravity=self.gravity.copy(), pi=pi[order], pj=pj[order],
                        g0=self.g0[both][order].copy(), ut=ut[order], state=self.state[both][order].copy(),
                        time=self.time)

    def remove(self, ids):
        """The assembly without the particles ``ids`` (and their pairs): :meth:`subset` of the others."""
        drop = np.zeros(self.n, bool)
        drop[self._ids(ids, "ids")] = True
        return self.subset(~drop)

    # ------------------------------------------------- boundary conditions
    def fix(self, ids, rotation=False):
        """Hold particles in place (prescribed zero velocity).

        Parameters
        ----------
        ids : array_like of int or bool mask
            Particles to fix.
        rotation : bool
            Also hold their rotation.
        """
        self.prescribe_velocity(ids, (0.0, 0.0), rotation=rotation)

    def prescribe_velocity(self, ids, velocity, rotation=False):
        """Prescribe the translational velocity of particles [m/s].

        ``velocity`` is a (2,) vector for all of them or an (k, 2) array, one
        row per id. ``rotation=True`` also holds their rotation; otherwise it
        stays as it was (free unless set by :meth:`fix_rotation`).
        """
        ids = self._ids(ids, "ids")
        vel = np.asarray(velocity, dtype=float)
        if vel.shape not in ((2,), (len(ids), 2)):
            raise ValueError(f"velocity: expected (2,) or ({len(ids)}, 2), got shape {vel.shape}")
        _finite("velocity", vel)
        self.kinematic[ids] = True
        self.v_prescribed[ids] = vel
        # v keeps the velocity of the last step: the next step's tangential increment must use the
        # motion that brought the particle here (the integrator applies v_prescribed from then on)
        if rotation:
            self.fix_rotation(ids)

    def fix_rotation(self, ids):
        """Hold the rotation of particles (omega = 0)."""
        ids = self._ids(ids, "ids")
        self.rot_fixed[ids] = True
        self.omega[ids] = 0.0

    def release(self, ids=None):
        """Make particles free again (translation and rotation); all if None."""
        ids = np.arange(self.n) if ids is None else self._ids(ids, "ids")
        self.kinematic[ids] = False
        self.rot_fixed[ids] = False
        self.v_prescribed[ids] = 0.0
        self.reaction[ids] = 0.0
        self.reaction_moment[ids] = 0.0

    def apply_force(self, ids, force, torque=0.0):
        """Set the external force [N/m] (and torque [N m/m]) on particles."""
        ids = self._ids(ids, "ids")
        f = np.asarray(force, dtype=float)
        if f.shape not in ((2,), (len(ids), 2)):
            raise ValueError(f"force: expected (2,) or ({len(ids)}, 2), got shape {f.shape}")
        _finite("force", f)
        _finite("torque", np.asarray(torque, dtype=float))
        self.f_ext[ids] = f
        self.t_ext[ids] = torque

    def _ids(self, ids, name):
        ids = np.asarray(ids)
        if ids.dtype == bool:
            if ids.shape != (self.n,):
                raise ValueError(f"{name}: a boolean mask needs {self.n} entries, got {ids.shape}")
            return np.flatnonzero(ids)
        if ids.ndim == 0:
            ids = ids.reshape(1)
        if ids.size and not np.issubdtype(ids.dtype, np.integer):
            raise ValueError(f"{name}: expected particle indices (integers), got dtype {ids.dtype}")
        ids = ids.astype(np.int64)
        bad = (ids < 0) | (ids >= self.n)
        if np.any(bad):
            raise ValueError(f"{name}: unknown particle index {int(ids[bad][0])} "
                             f"(the assembly has particles 0..{self.n - 1})")
        return ids

    # -------------------------------------------------------------- checks
    def validate(self):
        """Check shapes and values before a run; raise ValueError naming the array."""
        n = self.n
        shapes = {"x": (n, 2), "r": (n,), "mass": (n,), "inertia": (n,), "v": (n, 2),
                  "omega": (n,), "theta": (n,), "kinematic": (n,), "v_prescribed": (n, 2),
                  "rot_fixed": (n,), "f_ext": (n, 2), "t_ext": (n,), "gravity": (2,)}
        for name, shape in shapes.items():
            a = getattr(self, name)
            if np.shape(a) != shape:
                raise ValueError(f"{name}: expected shape {shape}, got {np.shape(a)}")
        p = len(self.pi)
        for name in ("pj", "g0", "ut", "state"):
            if np.shape(getattr(self, name)) != (p,):
                raise ValueError(f"{name}: expected {p} entries (one per pair), got {np.shape(getattr(self, name))}")
        for name in ("x", "r", "mass", "inertia", "v", "omega", "v_prescribed", "f_ext", "t_ext",
                     "gravity", "g0", "ut"):
            _finite(name, getattr(self, name))
        for name in ("r", "mass", "inertia"):
            a = getattr(self, name)
            if np.any(a <= 0):
                k = int(np.argmin(a))
                raise ValueError(f"{name}: must be positive; particle {k} has {a[k]!r}")
        if p:
            if self.pi.min() < 0 or self.pj.max() >= n:
                raise ValueError(f"pi/pj: pair refers to a particle outside 0..{n - 1}")
            if np.any(self.pi >= self.pj):
                raise ValueError("pi/pj: each pair needs pi < pj")


def _finite(name, a):
    a = np.asarray(a)
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"{name}: non-finite value {a[tuple(bad)]!r} at index {tuple(int(b) for b in bad)}")
