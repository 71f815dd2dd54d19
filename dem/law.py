"""Parameters of the contact law and of the damping (plain dataclasses)."""
import math
from dataclasses import dataclass


@dataclass(frozen=True)
class ContactLaw:
    """Linear elastic-perfectly-brittle bonds and Coulomb contacts.

    Parameters
    ----------
    kn, kt : float
        Normal and tangential contact stiffness [N/m per metre of thickness,
        i.e. Pa]. ``kt`` may be zero.
    friction : float
        Coulomb coefficient of broken bonds and new contacts.
    tensile_strength, shear_strength : float
        Bond strengths [N per metre of thickness]; a bond breaks when its
        normal force exceeds ``tensile_strength`` (tension positive) or the
        magnitude of its tangential force exceeds ``shear_strength``.
        Default: unbreakable.
    """

    kn: float
    kt: float
    friction: float = 0.5
    tensile_strength: float = math.inf
    shear_strength: float = math.inf

    def __post_init__(self):
        for name in ("kn", "kt", "friction", "tensile_strength", "shear_strength"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or math.isnan(value):
                raise ValueError(f"{name}: expected a number, got {value!r}")
        if not (0 < self.kn < math.inf):
            raise ValueError(f"kn: must be positive and finite, got {self.kn!r}")
        if not (0 <= self.kt < math.inf):
            raise ValueError(f"kt: must be non-negative and finite, got {self.kt!r}")
        if self.friction < 0 or math.isinf(self.friction):
            raise ValueError(f"friction: must be a finite number >= 0, got {self.friction!r}")
        for name in ("tensile_strength", "shear_strength"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: must be >= 0 (inf for unbreakable), got {getattr(self, name)!r}")


@dataclass(frozen=True)
class Damping:
    """Non-viscous (local) and contact damping.

    Parameters
    ----------
    alpha_t, alpha_r : float
        Non-viscous damping factors in [0, 1) for translation and rotation
        (the paper's alpha_t, alpha_r): F_damp = -alpha_t |F| v/|v|,
        T_damp = -alpha_r |T| sgn(omega). ``alpha_r=None`` takes ``alpha_t``.
    xi_n, xi_t : float
        Contact damping as a fraction of critical, c = xi 2 sqrt(k m_i m_j/(m_i+m_j)),
        normal and tangential. ``xi_t=None`` takes ``xi_n``.
    """

    alpha_t: float = 0.4
    alpha_r: float = None
    xi_n: float = 0.8
    xi_t: float = None

    def __post_init__(self):
        if self.alpha_r is None:
            object.__setattr__(self, "alpha_r", self.alpha_t)
        if self.xi_t is None:
            object.__setattr__(self, "xi_t", self.xi_n)
        for name in ("alpha_t", "alpha_r"):
            a = getattr(self, name)
            if not isinstance(a, (int, float)) or not (0 <= a < 1):
                raise ValueError(f"{name}: expected a number in [0, 1), got {a!r}")
        for name in ("xi_n", "xi_t"):
            a = getattr(self, name)
            if not isinstance(a, (int, float)) or not (0 <= a < math.inf):
                raise ValueError(f"{name}: expected a finite number >= 0, got {a!r}")
