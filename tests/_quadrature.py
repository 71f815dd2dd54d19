"""Independent reference areas by numerical quadrature (shared by the tests)."""
import numpy as np
from scipy.integrate import quad


def circle_rectangle_quadrature(c, R, x0, x1, y0, y1):
    """Area of disc ∩ axis-aligned rectangle by quadrature with breakpoints."""
    cx, cy = c
    a, b = max(x0, cx - R), min(x1, cx + R)
    if a >= b:
        return 0.0
    kinks = [cx + s * np.sqrt(R * R - (y - cy) ** 2) for y in (y0, y1) for s in (-1, 1)
             if abs(y - cy) < R]
    kinks = [k for k in kinks if a < k < b]

    def length(x):
        h = np.sqrt(max(R * R - (x - cx) ** 2, 0.0))
        return max(0.0, min(y1, cy + h) - max(y0, cy - h))
    return quad(length, a, b, points=kinks or None, limit=400, epsabs=1e-14, epsrel=1e-12)[0]
