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
#: most stress points read (a BEM's internal points are 10^3-10^5; 10^6 triangulate in seconds)
MAX_POINTS = 1_000_000
#: largest stress-points file read [bytes] (10^6 rows of five numbers fit well within it)
MAX_BYTES = 256 * 2**20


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
        if len(xy) > MAX_POINTS:
            raise ValueError(f"{source}: {len(xy)} stress points; at most {MAX_POINTS} are read (thin them out: "
                             "the DEM zone needs a few per RVE)")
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
        _check_file(path)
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


def _check_file(path):
    """A regular file of at most :data:`MAX_BYTES` (a FIFO would block, a device never end)."""
    import stat

    try:
        st = path.stat()
    except OSError:
        raise ValueError(f"{path}: no such stress-points file") from None
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{path}: not a regular file (a folder, device or pipe); expected a stress-points file")
    if st.st_size > MAX_BYTES:
        raise ValueError(f"{path}: {st.st_size / 2**20:.0f} MB is more than the {MAX_BYTES // 2**20} MB of stress "
                         f"points insitu reads (at most {MAX_POINTS} points)")


def _read_npz(path):
    """The columns of an NPZ; anything that is not a readable NPZ of them is a ValueError naming the file."""
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as z:
            files = z.files
            missing = [c for c in COLUMNS if c not in files]
            if missing:
                raise ValueError(f"{path}: missing array(s) {', '.join(missing)}; expected {', '.join(COLUMNS)}")
            cols = {}
            for c in COLUMNS:
                a = np.asarray(z[c])
                if a.dtype.kind not in "iuf" or a.size > MAX_POINTS:
                    raise ValueError(f"{path}: {c}: expected at most {MAX_POINTS} numbers, got an array of "
                                     f"{a.size} {a.dtype}")
                cols[c] = a.astype(float).ravel()
    except ValueError as e:
        if str(e).startswith(str(path)):
            raise
        raise ValueError(f"{path}: not a readable NPZ of {', '.join(COLUMNS)} ({type(e).__name__})") from None
    except (OSError, EOFError, zipfile.BadZipFile, KeyError, RuntimeError) as e:
        raise ValueError(f"{path}: not a readable NPZ of {', '.join(COLUMNS)} ({type(e).__name__})") from None
    sizes = {len(v) for v in cols.values()}
    if len(sizes) != 1:
        raise ValueError(f"{path}: the arrays {', '.join(COLUMNS)} differ in length")
    return cols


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
    if len(rows) - 1 > MAX_POINTS:
        raise ValueError(f"{path}: {len(rows) - 1} rows; at most {MAX_POINTS} stress points are read")
    fast = _parse_fast(rows[1:], len(names), index)
    if fast is not None:
        return {c: fast[:, j] for j, c in enumerate(COLUMNS)}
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


def _parse_fast(rows, width, index):
    """All rows at once, or None where any row is wrong (the line-by-line reader then names it)."""
    if any(ln.count(",") != width - 1 for _, ln in rows):
        return None
    try:
        table = np.array(",".join(ln for _, ln in rows).split(","), dtype=float).reshape(len(rows), width)
    except ValueError:
        return None
    table = table[:, index]
    return table if np.all(np.isfinite(table)) else None
