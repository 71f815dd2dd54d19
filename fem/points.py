"""Virgin stress given at points by another code (e.g. a BEM's internal stress points).

The file holds columns ``x, y, sxx, syy, sxy`` (SI units, tension positive):
a CSV with that header (any column order, ``#`` comments allowed) or an NPZ
with those arrays. Values between the points are interpolated linearly on
their Delaunay triangulation; points outside its hull are refused.
"""
from pathlib import Path

import numpy as np
from scipy.interpolate import LinearNDInterpolator

COLUMNS = ("x", "y", "sxx", "syy", "sxy")


class PointStress:
    """Stress field interpolated from scattered points.

    Parameters
    ----------
    xy : (n, 2) float
        Point coordinates [m].
    stress : (n, 3) float
        ``(sxx, syy, sxy)`` [Pa] at the points.
    source : str
        Name for messages.
    """

    def __init__(self, xy, stress, source="<points>"):
        xy = np.asarray(xy, float)
        stress = np.asarray(stress, float)
        if xy.ndim != 2 or xy.shape[1] != 2 or stress.shape != (len(xy), 3):
            raise ValueError(f"{source}: expected x, y and sxx, syy, sxy for every point")
        if len(xy) < 3:
            raise ValueError(f"{source}: {len(xy)} stress points; at least 3 (not on one line) are needed")
        bad = ~np.all(np.isfinite(np.column_stack([xy, stress])), axis=1)
        if np.any(bad):
            raise ValueError(f"{source}: non-finite value in row {int(np.argmax(bad)) + 1} of the data")
        if len(np.unique(xy, axis=0)) < len(xy):
            raise ValueError(f"{source}: repeated point coordinates")
        try:
            self._interp = LinearNDInterpolator(xy, stress)
        except Exception as e:                   # Qhull: all points on a line
            raise ValueError(f"{source}: the points span no area ({type(e).__name__})") from None
        self.xy, self.stress, self.source = xy, stress, source

    @classmethod
    def from_file(cls, path):
        """Read a CSV (header ``x,y,sxx,syy,sxy``) or an NPZ (arrays of those names).

        Raises
        ------
        ValueError
            Naming the file, and for a CSV the line: a missing column, a row
            of the wrong length, a value that is not a finite number.
        """
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"{path}: no such stress-points file")
        if path.suffix.lower() == ".npz":
            cols = _read_npz(path)
        else:
            cols = _read_csv(path)
        return cls(np.column_stack([cols["x"], cols["y"]]),
                   np.column_stack([cols["sxx"], cols["syy"], cols["sxy"]]), str(path))

    def stress_at(self, points):
        """``(sxx, syy, sxy)`` [Pa] at points (m, 2); a point outside the data's hull raises ValueError."""
        x = np.atleast_2d(np.asarray(points, float))
        s = self._interp(x)
        out = np.flatnonzero(np.isnan(s[:, 0]))
        if len(out):
            raise ValueError(f"{self.source}: {len(out)} of {len(x)} points lie outside the stress points' "
                             f"hull, the first at ({x[out[0], 0]:.6g}, {x[out[0], 1]:.6g}) m")
        return s


def _read_npz(path):
    try:
        with np.load(path) as z:
            missing = [c for c in COLUMNS if c not in z.files]
            if missing:
                raise ValueError(f"{path}: missing array(s) {', '.join(missing)}; expected {', '.join(COLUMNS)}")
            return {c: np.asarray(z[c], float).ravel() for c in COLUMNS}
    except (OSError, ValueError, EOFError) as e:
        if str(e).startswith(str(path)):
            raise
        raise ValueError(f"{path}: not a readable NPZ of {', '.join(COLUMNS)} ({type(e).__name__})") from None


def _read_csv(path):
    """Columns of a comma-separated table with a header, checked line by line (1-based file lines)."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text (UTF-8) file; expected a CSV with the header "
                         f"{','.join(COLUMNS)}") from None
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e.strerror or e})") from None
    rows = [(k, ln.split("#", 1)[0].strip()) for k, ln in enumerate(text.splitlines(), start=1)]
    rows = [(k, ln) for k, ln in rows if ln]
    if not rows:
        raise ValueError(f"{path}: empty; expected a CSV with the header {','.join(COLUMNS)}")
    head_line, head = rows[0]
    names = [h.strip().lower() for h in head.split(",")]
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        raise ValueError(f"{path}: line {head_line}: missing column(s) {', '.join(missing)} in the header; "
                         f"expected {', '.join(COLUMNS)}")
    index = [names.index(c) for c in COLUMNS]
    values = np.empty((len(rows) - 1, len(COLUMNS)))
    for r, (k, ln) in enumerate(rows[1:]):
        fields = ln.split(",")
        if len(fields) != len(names):
            raise ValueError(f"{path}: line {k}: {len(fields)} values, the header has {len(names)}")
        for c, i in enumerate(index):
            try:
                v = float(fields[i])
            except ValueError:
                raise ValueError(f"{path}: line {k}: {COLUMNS[c]} = {fields[i].strip()!r} is not a number") from None
            if not np.isfinite(v):
                raise ValueError(f"{path}: line {k}: {COLUMNS[c]} = {fields[i].strip()} is not finite")
            values[r, c] = v
    return {c: values[:, j] for j, c in enumerate(COLUMNS)}
