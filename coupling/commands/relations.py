"""``insitu relations``: the micro-parameter relations (the paper's Fig. 9), shipped or measured again."""
from pathlib import Path

from dem import calibrate

from ..report import plots
from ..report.folder import output_folder
from ..report.progress import Progress


def relations(out, regenerate=False):
    """Plot the relations into ``out`` (measuring them again first with ``regenerate``, ~35 s).

    Returns
    -------
    (float, float)
        The reachable Poisson's ratio band.
    """
    with output_folder(out, command="relations") as stage:
        if regenerate:
            bar = Progress("relations")
            calibrate.regenerate(stage / "micro_relations.json", progress=lambda k, n: bar.update(k / n))
            bar.done(f"wrote {Path(out) / 'micro_relations.json'}")
            table = calibrate.load_table(stage / "micro_relations.json")
        else:
            table = calibrate.load_table()
        plots.relations(table, stage / "micro_relations.png")
    return calibrate.reachable_nu(table)
