"""``insitu bench scale``: packing and static installation against the disc count.

Each size runs in a process of its own (``python -m coupling.commands.scale N``),
so that its peak resident memory is its own: a square of discs of mean radius
:data:`MEAN_RADIUS` sized to hold about N of them, under a uniform anisotropic
stress, installed statically with calibration (``[install] strategy =
"static"``, the default accuracy), no VTK. Each size prints one JSON line
``bench, particles, packing_s, install_s, total_s, peak_rss_mb`` (``install_s``:
the installation with its calibration, report.json's ``timing.calibration_s``; ``total_s``: the whole
run, the scene's target and the output included); the sizes
together give ``scale.csv`` and ``scale.png`` (each stage's time against N,
log-log, with the fitted exponents) in the output folder.
"""
import json
import math
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

#: the discs' mean radius [m] (the issue's 1 cm; the square's side follows from N)
MEAN_RADIUS = 0.01
#: the target [Pa] (the paper's square)
STRESS = {"sxx": -2.0e6, "syy": -8.0e6, "sxy": 0.0}
#: the disc count per unit area at the packer's porosity and CV 0.25, times r^2 [-]
PACKING_DENSITY = (1.0 - 0.09) / (math.pi * (1.0 + 0.25 ** 2))
#: the CSV's columns
COLUMNS = ("particles", "packing_s", "install_s", "total_s", "peak_rss_mb")


def scene(n):
    """The scene of about ``n`` discs: a square of side ``sqrt(n / density) r``."""
    side = math.sqrt(n / PACKING_DENSITY) * MEAN_RADIUS
    h = 0.5 * side
    return {"name": f"scale_{n}", "material": {"E": 16.5e9, "nu": 0.19, "density": 2600.0},
            "virgin_stress": {"kind": "uniform", **STRESS},
            "domain": {"polygon": [[-h, -h], [h, -h], [h, h], [-h, h]]},
            "particles": {"mean_radius": MEAN_RADIUS, "seed": 1},
            "install": {"strategy": "static", "calibrate": True},
            "output": {"vtk": False}}


def measure(n):
    """One size, in this process: the row of :data:`COLUMNS` (``bench``: ``"scale"``)."""
    from coupling import run_scene

    with tempfile.TemporaryDirectory(prefix="insitu-scale-") as tmp:
        t0 = time.perf_counter()
        report = run_scene(scene(n), out=f"{tmp}/out", progress=False).report
        total = time.perf_counter() - t0
    timing = report["timing"]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0          # kB on Linux
    return {"bench": "scale", "particles": int(report["n_particles"]), "packing_s": round(timing["packing_s"], 3),
            "install_s": round(timing["calibration_s"], 3), "total_s": round(total, 3),
            "peak_rss_mb": round(peak, 1), "runs": len(report["calibration"]["iterations"]),
            "converged": bool(report["converged"]),
            "relative_error": float(report["relative_error"]["norm"])}


def run(sizes, stream=None):
    """Each size in a fresh process; yields the rows as they come.

    Raises
    ------
    RuntimeError
        A size's process failed (its last stderr line in the message).
    """
    for n in sizes:
        p = subprocess.run([sys.executable, "-m", "coupling.commands.scale", str(int(n))], capture_output=True,
                           text=True)
        if p.returncode != 0:
            last = (p.stderr.strip().splitlines() or ["no message"])[-1]
            raise RuntimeError(f"bench scale: the run of {n} discs failed (exit {p.returncode}): {last}")
        yield json.loads(p.stdout.strip().splitlines()[-1])


def exponents(rows, key):
    """The fitted exponent b of ``t = a N^b`` over the rows (None with fewer than two sizes)."""
    n = np.array([r["particles"] for r in rows], float)
    t = np.array([r[key] for r in rows], float)
    ok = (n > 0) & (t > 0)
    if np.count_nonzero(ok) < 2 or np.ptp(np.log(n[ok])) == 0:
        return None
    return float(np.polyfit(np.log(n[ok]), np.log(t[ok]), 1)[0])


def write_csv(path, rows):
    """scale.csv: one row per size, :data:`COLUMNS`."""
    lines = [",".join(COLUMNS)] + [",".join(str(r[c]) for c in COLUMNS) for r in rows]
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    from coupling.scene import SceneError

    try:
        print(json.dumps(measure(int(sys.argv[1]))), flush=True)
    except (SceneError, ValueError) as error:      # a size the scene cannot have: its one line, for run()
        print(" ".join(str(error).split()), file=sys.stderr)
        sys.exit(2)
