"""What the commands print: the one-screen summaries of a run, a check and a packing."""
import sys

from dem.resources import size_text
from dem.stress import COMPONENTS

from ..physics.handover import FORCE_BALANCE_BOUNDS


def _handover_lines(h):
    if h is None:
        return []
    fb = h["force_balance_error"]
    lines = [f"hand-over: {h['n_interface_nodes']} FE nodes ({', '.join(h['interfaces'])}), "
             f"{h['n_boundary_particles']} boundary particles ({h['particles_per_node']['mean']:.0f} per node, "
             f"at least {h['particles_per_node']['min']}); force balance resultant {fb['resultant']:.2e}, "
             f"nodal rms {fb['nodal_rms']:.3f}"
             + (f"; round trip {h['round_trip']['max']:.2e} of {h['round_trip']['scale']:.3g} m"
                if h.get("round_trip") else "")]
    if fb["nodal_rms"] > FORCE_BALANCE_BOUNDS["nodal_rms"]:
        lines.append(f"  note: nodal rms above {FORCE_BALANCE_BOUNDS['nodal_rms']}: the interface nodes gather too few "
                     "particles; coarsen the FE mesh along the zone (README: sizing the interface)")
    return lines


def _files_line(files):
    """The output files, a time series as one entry."""
    steps = [f for f in files if f.startswith("particles_") and f.endswith(".vtp")]
    rest = [f for f in files if f not in steps]
    return ", ".join(f"{f} ({len(steps)} steps)" if f == "particles.pvd" else f for f in rest)


def print_summary(report, out, stream=None):
    """A one-screen summary of a run."""
    e = report["relative_error"]
    ai = report.get("averaged_interior")
    lines = [
        f"{report['name']}: {report['n_particles']} particles, porosity {report['porosity']:.3f}, "
        f"coordination {report['coordination_number']:.2f}",
        f"contact kn = {report['contact']['kn']:.4g} Pa, kt/kn = {report['contact']['kt_kn']:.4f} "
        f"({len(report['calibration']['iterations'])} run(s)), strategy {report['strategy']}, "
        + (f"{report['steps']} steps of {report['dt']:.3g} s" if report["dt"] else "linear static solve"),
        "target   " + "  ".join(f"{c} {report['target'][c] / 1e6:9.4f}" for c in COMPONENTS) + " MPa",
        "averaged " + "  ".join(f"{c} {report['averaged'][c]['mean'] / 1e6:9.4f}" for c in COMPONENTS)
        + " MPa",
        f"relative error {e['norm']:.4f} (accuracy {report['accuracy']}), CV sxx "
        f"{report['averaged']['sxx']['cv'] or 0:.4f}, syy {report['averaged']['syy']['cv'] or 0:.4f}"
        + (f" (interior {ai['sxx']['cv'] or 0:.4f}, {ai['syy']['cv'] or 0:.4f})" if ai else "") + "; "
        f"field error rms {report['field_error']['rms'] if report['field_error']['rms'] is not None else float('nan'):.4f}",
        *_handover_lines(report.get("handover")),
        ("converged" if report["converged"] else f"NOT converged: {report['reason']}")
        + f"; {report['timing']['total_s']:.1f} s; wrote {out}",
    ]
    if report.get("files"):
        lines.append("files: " + _files_line(report["files"]))
    for w in report.get("warnings") or []:
        lines.append(f"warning: {w}")
    print("\n".join(lines), file=stream or sys.stdout)


def format_check(c):
    """The one-screen text of :func:`check_scene`."""
    s = c["seconds"]
    head = [
        f"{c['name']}: scene valid",
        f"target     {c['target']}",
        f"DEM zone   {c['zone_area']:.4g} m2, about {c['particles']} particles",
        f"contact    kn = {c['contact']['kn']:.4g} Pa, kt/kn = {c['contact']['kt_kn']:.4f} ({c['contact']['source']})",
        f"memory     about {size_text(c['memory_bytes'])} at the packing's peak ({size_text(c['memory_available_bytes'])} "
        f"available)",
    ]
    if s is None:
        return "\n".join(head + [f"warning: {w}" for w in c["warnings"]])
    return "\n".join(head + [
        ("strategy   static: one sparse solve per run, no time steps" if c["strategy"] == "static" else
         f"time step  {c['dt']:.3g} s; loading {c['steps']['loading']} steps, relaxation until quasi-static, "
         f"~{c['steps']['relaxation_min']} steps (relax_time), at most {c['steps']['relaxation_max']}"),
        f"time       packing ~{s['packing']:.0f} s, each installation run ~{s['per_run']:.0f} s "
        f"(at most {s['per_run_max']:.0f} s); "
        f"~{s['typical']:.0f} s in all with {'a calibration of usually 1-2 runs' if c['calibrate'] else 'one run'}",
    ] + [f"warning: {w}" for w in c["warnings"]])


def table1(stats, name):
    """The statistics in the layout of the paper's Table 1 (a text block)."""
    rad = stats["radius"]
    rows = [
        ("Number of particles", f"{stats['n_particles']:d}"),
        ("Mean radius (mm)", f"{rad['mean'] * 1e3:.2f}"),
        ("Standard deviation (mm)", f"{rad['std'] * 1e3:.2f}"),
        ("Coefficient of variation - CV", f"{rad['cv']:.3f}"),
        ("Minimum radius (mm)", f"{rad['min'] * 1e3:.2f}"),
        ("Maximum radius (mm)", f"{rad['max'] * 1e3:.2f}"),
        ("Porosity", f"{stats['porosity']:.3f}"),
        ("Coordination number", f"{stats['coordination_number']:.2f}"),
        ("Max overlap / smaller radius", f"{stats['max_overlap_ratio']:.3f}"),
        ("Max protrusion / radius", f"{stats['max_protrusion_ratio']:.3f}"),
        ("Rattlers (< 2 bonds)", f"{stats['rattler_fraction']:.4f}"),
        ("Fabric anisotropy", f"{stats['fabric_anisotropy']:.4f}"),
        ("Packing time (s)", f"{stats['seconds']:.2f}"),
    ]
    width = max(len(a) for a, _ in rows)
    lines = [f"{'Description':<{width}}  {name}"] + [f"{a:<{width}}  {b}" for a, b in rows]
    return "\n".join(lines)


def print_excavation(report, out, stream=None):
    """The terminal summary of ``insitu excavate``: the wall, each stage, the verdict."""
    stream = stream or sys.stdout
    w = report["wall"]
    p = print
    p(f"{report['name']}: {report['n_removed']} particles excavated, {report['n_particles']} remain; wall of "
      f"{w['n_discs']} discs, effective radius {w['effective_radius']:.4g} m (outline {w['outline_radius']:.4g} m)",
      file=stream)
    c = report["coupling"]
    p(f"boundary {report['boundary']}" + (f": {c['n_interface_nodes']} FE nodes drive {c['n_slaves']} particles"
                                          if c else "") + f"; dt {report['dt']:.3g} s "
      f"({report['dt'] / report['dt_stable']:.2f} of the coupled limit)", file=stream)
    static = report["method"] == "static"
    p(f"method {report['method']} ({report['method_why']})", file=stream)
    p(f"stage  lambda   {'newton' if static else ' steps'}   ratio     {'overload' if static else '  broken'}  crown mm  "
      "invert mm  left mm  right mm  interface resultant", file=stream)
    for k, s in enumerate(report["stages"]):
        cv, fb = s["convergence"], s["force_balance_error"]
        p(f"{k + 1:5d}  {s['lambda']:6.3g}  {s['steps']:6d}  {s['unbalanced_ratio']:.2e}  "
          f"{s['n_overloaded'] if static else s['n_broken']:8d}  "
          f"{cv['crown'] * 1e3:8.4f}  {cv['invert'] * 1e3:9.4f}  {cv['left'] * 1e3:7.4f}  {cv['right'] * 1e3:8.4f}"
          f"  {'-' if fb is None else format(fb['resultant'], '.2e')}", file=stream)
    for warning in report["warnings"]:
        p(f"warning: {warning}", file=stream)
    verdict = "done" if report["converged"] else f"NOT converged: {report['reason']}"
    p(f"{verdict}; {report['timing']['total_s']:.1f} s; wrote {out}", file=stream)
    p(_files_line(report["files"]), file=stream)
