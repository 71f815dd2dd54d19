"""``insitu bench NAME``: the benchmarks, each printing one JSON object a line.

``dem`` (the explicit step), ``coupling`` (the extra cost of master nodes
driving the rim, as in the excavation's coupling to the far field), ``packing``, ``tradeoff`` (speed against accuracy
of the installation methods) and ``stability`` (where the explicit method
fails, in the installation and in the excavation coupled to the far field). Sizes beyond what the machine's memory holds are refused before
any work.
"""
import math
import sys

from dem.packing import BYTES_PER_DISC
from dem.resources import available_memory, size_text
from dem.static.factor import default_solver

from ..excavation.stability import coupled_stability
from ..report import plots
from ..report.files import json_line
from ..report.folder import output_folder
from ..report.progress import Progress
from ..scene.plan import DEM_BYTES_PER_DISC, STATIC_BYTES_PER_DISC
from ..scene.schema import SceneError
from . import scale as scaling
from . import tradeoff

#: default sizes of each benchmark (particle counts)
SIZES = {"dem": "4000,16000,64000,256000", "coupling": "16000,64000,256000", "packing": "10000,100000,1000000", "tradeoff": "4000",
         "stability": "1000", "scale": "100000,1000000"}
#: the paper's square: about 4 060 discs at its mean radius (the size axis scales the radius)
SQUARE_DISCS = 4060.0
#: the micro-parameters every tradeoff run of the paper's square uses (so each targets the same state)
SQUARE_KN, SQUARE_KT_KN = 12.55e9, 0.2386


def check_memory(name, sizes, available=None):
    """SceneError naming ``--sizes`` where a size needs more memory than the machine has."""
    per_disc = {"dem": DEM_BYTES_PER_DISC, "coupling": DEM_BYTES_PER_DISC, "packing": BYTES_PER_DISC,
                "scale": STATIC_BYTES_PER_DISC[default_solver()]}.get(name, max(BYTES_PER_DISC, DEM_BYTES_PER_DISC))
    have = available_memory() if available is None else available
    for n in sizes:
        if n * per_disc > have:
            raise SceneError(f"--sizes: {n} discs need about {size_text(n * per_disc)} of memory; this machine "
                             f"has {size_text(have)} available (at most about {int(have / per_disc)} discs)")


def throughput(name, sizes, steps=None, threads=None, repeat=3, stream=None):
    """``dem``, ``coupling`` or ``packing``: one JSON line per size on ``stream`` (stdout)."""
    from dem.benchmark import bench_coupling, bench_dem

    from .pack import bench_packing

    for n in sizes:
        if name == "dem":
            row = bench_dem(n, steps=steps, threads=threads, repeat=repeat)
        elif name == "coupling":
            row = bench_coupling(n, steps=steps, repeat=repeat)
        else:
            try:
                row = bench_packing(n)
            except ValueError as e:
                raise SceneError(f"--sizes: {e}") from None
        print(json_line(row), file=stream or sys.stdout, flush=True)


def _emit(rows, into, bar):
    """Print each row as a JSON line as it comes, keep it in ``into``, then close the progress bar."""
    for row in rows:
        into.append(row)
        print(json_line(row), flush=True)
    bar.done()


def run_tradeoff(sizes, out=None, scene=None):
    """Sweep the methods on the paper's square (or ``scene``), one packing per size; CSV and PNG into ``out``."""
    base = scene if scene is not None else tradeoff.paper_square()
    protect = [base["path"]] if base["path"] else []
    out = out or "out/tradeoff"
    with output_folder(out, protect=protect, command="bench tradeoff") as stage:
        rows = []
        for n in sizes:
            r = base["particles"]["mean_radius"] * math.sqrt(SQUARE_DISCS / n) if scene is None else None
            bar = Progress(f"tradeoff {n}")
            _emit(tradeoff.sweep(base, kn=SQUARE_KN if scene is None else None,
                                 kt_kn=SQUARE_KT_KN if scene is None else None,
                                 variants=tradeoff.default_variants(n), mean_radius=r,
                                 progress=lambda k, m: bar.update(k / m)), rows, bar)
        tradeoff.write_csv(stage / "tradeoff.csv", rows)
        plots.tradeoff(stage / "tradeoff.png", rows)
    print(f"wrote {out}: tradeoff.csv, tradeoff.png", file=sys.stderr)


def run_stability(n, out=None):
    """Strategy A around the stable time step for several dampings, then the coupled excavation stage
    (:mod:`coupling.excavation.stability`); CSV and PNG into ``out``."""
    scene = tradeoff.paper_square()
    scene["particles"]["mean_radius"] *= math.sqrt(SQUARE_DISCS / n)
    scene["install"]["relax_time"] = 3e-3
    out = out or "out/stability"
    with output_folder(out, command="bench stability") as stage:
        bar = Progress("stability")
        rows = []
        _emit(tradeoff.stability(scene, SQUARE_KN, SQUARE_KT_KN, progress=lambda k, m: bar.update(k / m)), rows,
              bar)
        bar = Progress("stability, coupled")
        _emit(coupled_stability(progress=lambda k, m: bar.update(k / m)), rows, bar)
        tradeoff.write_csv(stage / "stability.csv", rows)
        plots.stability(stage / "stability.png", rows)
    print(f"wrote {out}: stability.csv, stability.png", file=sys.stderr)


def run_scale(sizes, out=None):
    """Packing and static installation per size, each in a process of its own; CSV and PNG into ``out``."""
    out = out or "out/scale"
    with output_folder(out, command="bench scale") as stage:
        rows = []
        bar = Progress("scale")
        try:
            for k, row in enumerate(scaling.run(sizes)):
                rows.append(row)
                print(json_line(row), flush=True)
                bar.update((k + 1) / len(sizes))
        except RuntimeError as e:
            raise SceneError(f"--sizes: {e}") from None
        bar.done()
        fits = {key: scaling.exponents(rows, key) for key in ("packing_s", "install_s", "total_s")}
        scaling.write_csv(stage / "scale.csv", rows)
        plots.scale(stage / "scale.png", rows, fits)
    print(f"wrote {out}: scale.csv, scale.png; exponents " + ", ".join(
        f"{k} {'-' if v is None else format(v, '.2f')}" for k, v in fits.items()), file=sys.stderr)
