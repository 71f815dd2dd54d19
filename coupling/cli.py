"""The ``insitu`` command line.

Exit status: 0 done, 2 bad input (one message on stderr, no traceback),
3 no quasi-static state or accuracy missed, 4 numerical instability.
"""
import sys
import unicodedata
from pathlib import Path


class InputError(Exception):
    """Bad input on the command line or in a scene: exit status 2."""


#: the largest particle count a benchmark takes (beyond, the memory check speaks first anyway)
MAX_BENCH_SIZE = 10**8


def _int_list(text, name):
    """Comma-separated whole numbers in [1, MAX_BENCH_SIZE] (``1e5`` is taken, ``inf`` or ``1.5`` not)."""
    values = []
    for v in (t.strip() for t in text.split(",")):
        if not v:
            continue
        try:
            f = float(v)
        except ValueError:
            raise InputError(f"{name}: expected comma-separated whole numbers, got {text!r}") from None
        if not (f == f and abs(f) < float("inf")) or f != int(f):
            raise InputError(f"{name}: expected whole numbers, got {v!r}")
        values.append(int(f))
    if not values or min(values) < 1 or max(values) > MAX_BENCH_SIZE:
        raise InputError(f"{name}: expected whole numbers from 1 to {MAX_BENCH_SIZE:.0e}, got {text!r}")
    return values


def _bench(args):
    import numba

    from .commands import bench

    if args.name not in bench.SIZES:
        raise InputError(f"bench: unknown benchmark {args.name!r} (available: {', '.join(bench.SIZES)})")
    sizes = _int_list(args.sizes or bench.SIZES[args.name], "--sizes")
    if args.threads is not None and not 1 <= args.threads <= numba.config.NUMBA_NUM_THREADS:
        raise InputError(f"--threads: expected 1..{numba.config.NUMBA_NUM_THREADS} "
                         f"(this machine's numba threads), got {args.threads}")
    if args.steps is not None and not 1 <= args.steps <= 10**9:
        raise InputError(f"--steps: expected a number of steps from 1 to 1e9, got {args.steps}")
    if not 1 <= args.repeat <= 1000:
        raise InputError(f"--repeat: expected 1 to 1000 repetitions, got {args.repeat}")
    bench.check_memory(args.name, sizes)
    if args.threads is not None:
        numba.set_num_threads(args.threads)
    if args.name == "tradeoff":
        bench.run_tradeoff(sizes, args.out, _load(args.scene) if args.scene else None)
    elif args.name == "stability":
        bench.run_stability(sizes[0], args.out)
    elif args.name == "scale":
        bench.run_scale(sizes, args.out)
    else:
        bench.throughput(args.name, sizes, steps=args.steps, threads=args.threads, repeat=args.repeat)
    return 0


def _load(path):
    from .scene import load_scene

    return load_scene(path)


def _pack(args):
    from .commands.pack import default_out, pack_scene
    from .report.summary import table1

    scene = _load(args.scene)
    out = Path(args.out) if args.out else default_out(scene)
    stats = pack_scene(scene, out)
    print(table1(stats, scene["name"]))
    for w in stats["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    print(f"wrote {out}/packing.json, packing.vtp, radius_histogram.png, contact_directions.png")
    return 0


def _run(args):
    from .commands.run import exit_status, run_scene
    from .report.summary import print_summary

    scene = _load(args.scene)
    out = Path(args.out) if args.out else Path("out") / scene["name"]
    report = run_scene(scene, out=out, progress=True).report
    print_summary(report, out)
    return exit_status(report)


def _excavate(args):
    from .commands.excavate import default_out, excavate_scene, exit_status
    from .report.summary import print_excavation

    scene = _load(args.scene)
    out = Path(args.out) if args.out else default_out(scene)
    report = excavate_scene(scene, out=out, start=args.start, progress=True).report
    print_excavation(report, out)
    return exit_status(report)


def _check(args):
    from .commands.check import check_scene
    from .report.summary import format_check

    print(format_check(check_scene(_load(args.scene), sample=not args.quick)))
    return 0


def _relations(args):
    from .commands.relations import relations

    lo, hi = relations(args.out, regenerate=args.regenerate)
    print(f"E/kn and nu against kt/kn: {Path(args.out) / 'micro_relations.png'}; reachable nu [{lo:.4f}, {hi:.4f}]")
    return 0


def _export(args):
    from .commands.export import export_lammps

    if args.engine != "lammps":
        raise InputError(f"export: unknown engine {args.engine!r} (available: lammps)")
    scene = _load(args.scene)
    out = Path(args.out) if args.out else Path("out") / f"{scene['name']}-lammps"
    meta = export_lammps(scene, out, progress=True)
    for w in meta["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    print(f"wrote {out}/in.insitu and {out}/data.insitu ({meta['n_particles']} discs, strategy "
          f"{meta['strategy']}); run it there: cd {out} && mpirun -np 4 lmp -in in.insitu; "
          f"then: insitu compare lammps {out}")
    return 0


def _compare(args):
    from .lammps.results import compare
    from .report.files import json_line

    if args.engine != "lammps":
        raise InputError(f"compare: unknown engine {args.engine!r} (available: lammps)")
    print(json_line(compare(args.folder)))
    return 0


def build_parser():
    import argparse

    from . import __version__

    p = argparse.ArgumentParser(prog="insitu", description=(
        "Virgin-stress installation in DEM subdomains of continuum rock models."))
    p.add_argument("--version", action="version", version=f"insitu {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="install the virgin stress of a scene: pack, load, relax, calibrate, report")
    r.add_argument("scene", help="scene file (TOML)")
    r.add_argument("--out", default=None, help="output folder (default out/<scene name>)")
    r.set_defaults(func=_run)
    x = sub.add_parser("excavate", help="excavate the scene's opening in stages from its installed state, the zone "
                                        "coupled to the elastic far field ([excavation] table)")
    x.add_argument("scene", help="scene file (TOML)")
    x.add_argument("--from", dest="start", default=None,
                   help="an `insitu run` output folder of the same scene to continue (default: install first)")
    x.add_argument("--out", default=None, help="output folder (default out/<scene name>-excavation)")
    x.set_defaults(func=_excavate)
    c = sub.add_parser("check", help="validate a scene and print what a run would model (particles, time step, "
                                     "steps, memory, time) without running it")
    c.add_argument("scene", help="scene file (TOML)")
    c.add_argument("--quick", action="store_true",
                   help="validate and estimate particles and memory only (no sample packing for the time step)")
    c.set_defaults(func=_check)
    k = sub.add_parser("pack", help="pack the scene's [domain] as given and report the packing's quality")
    k.add_argument("scene", help="scene file (TOML)")
    k.add_argument("--out", default=None, help="output folder (default out/<scene name>)")
    k.set_defaults(func=_pack)
    m = sub.add_parser("relations", help="plot the micro-parameter relations (the paper's Fig. 9); "
                                         "--regenerate measures them again on fresh packings")
    m.add_argument("--out", default="out/relations", help="output folder (default out/relations)")
    m.add_argument("--regenerate", action="store_true",
                   help="recompute the table (8 packings x 23 kt/kn values, ~35 s) into --out; "
                        "copy it to dem/data/micro_relations.json to ship it")
    m.set_defaults(func=_relations)
    e = sub.add_parser("export", help="write the scene's installation for another engine: "
                                      "export lammps SCENE --out DIR (data file + in.insitu)")
    e.add_argument("engine", help="engine: lammps")
    e.add_argument("scene", help="scene file (TOML)")
    e.add_argument("--out", default=None, help="output folder (default out/<scene name>-lammps)")
    e.set_defaults(func=_export)
    q = sub.add_parser("compare", help="read an engine's result of an export and print report.json's "
                                       "statistics as one JSON line: compare lammps DIR")
    q.add_argument("engine", help="engine: lammps")
    q.add_argument("folder", help="the export folder LAMMPS ran in")
    q.set_defaults(func=_compare)
    b = sub.add_parser("bench", help="run a benchmark, print one JSON object a line")
    b.add_argument("name", help="benchmark: dem | coupling | packing | tradeoff | stability | scale")
    b.add_argument("--sizes", default=None,
                   help="particle counts, comma-separated (dem: 4000,16000,64000,256000; "
                        "packing: 10000,100000,1000000)")
    b.add_argument("--steps", type=int, default=None, help="steps timed per size (default: ~3e7 particle-steps)")
    b.add_argument("--threads", type=int, default=None, help="numba threads (default: all cores)")
    b.add_argument("--repeat", type=int, default=3, help="timed repetitions, the fastest reported (default 3)")
    b.add_argument("--out", default=None, help="tradeoff, stability, scale: the folder for the CSV and the PNG "
                        "(default out/tradeoff, out/stability, out/scale)")
    b.add_argument("--scene", default=None, help="tradeoff: a scene instead of the paper's square (sizes ignored)")
    b.set_defaults(func=_bench)
    return p




def one_line(message):
    """``message`` with control characters (newlines from a file name or key, say) shown escaped."""
    return "".join(repr(c)[1:-1] if unicodedata.category(c) == "Cc" else c for c in message)


class Terminated(BaseException):
    """SIGTERM arrived: unwind like Ctrl-C (staging folders removed), then exit 143."""


def _on_sigterm(signum, frame):
    raise Terminated()


def _retry_swallowed_signal(unraisable):
    """``sys.unraisablehook``: a Ctrl-C or SIGTERM that landed in a finalizer is sent again, not lost.

    Python cannot raise from a garbage-collection callback; it would print
    "Exception ignored ... KeyboardInterrupt" and run on. A helper thread
    sends the signal again a moment later, when the main thread is back in
    ordinary code; other unraisable errors are reported as usual.
    """
    import os
    import signal
    import threading
    import time

    if isinstance(unraisable.exc_value, (KeyboardInterrupt, Terminated)):
        sig = signal.SIGINT if isinstance(unraisable.exc_value, KeyboardInterrupt) else signal.SIGTERM
        threading.Thread(target=lambda: (time.sleep(0.02), os.kill(os.getpid(), sig)), daemon=True).start()
    else:
        sys.__unraisablehook__(unraisable)


def _signal_behind(error):
    """The KeyboardInterrupt or Terminated that caused ``error``, if any.

    A signal handled while a numba function calls back into Python (loading
    its cache) comes out of the call as a SystemError with the handler's
    exception as its cause.
    """
    seen = set()
    e = error
    while e is not None and id(e) not in seen:
        if isinstance(e, (KeyboardInterrupt, Terminated)):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return None


def _input_errors():
    """The exception types that mean bad input (exit 2): named by the message, shown without a traceback."""
    from dem import TimeStepError

    from .lammps.results import ResultsError
    from .report.folder import OutputError
    from .scene import SceneError
    return (InputError, SceneError, OutputError, ResultsError, TimeStepError, ValueError)


def _dispatch(args):
    """Run the command; bad input of any layer becomes InputError, an instability exit status 4."""
    from dem import InstabilityError

    try:
        return args.func(args)
    except InstabilityError as e:
        print(f"insitu: numerical instability: {one_line(str(e))}", file=sys.stderr)
        return 4
    except _input_errors() as e:
        if _signal_behind(e) is not None:   # a Ctrl-C that surfaced as a ValueError is still a Ctrl-C
            raise
        raise InputError(str(e)) from None


def main(argv=None):
    """The ``insitu`` command: exit status 0 done, 2 bad input, 3 not converged, 4 instability,
    130 Ctrl-C, 143 SIGTERM (one line on stderr, never a traceback)."""
    import signal

    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:               # not the main thread (an embedding application): leave SIGTERM alone
        previous = None
    hook, sys.unraisablehook = sys.unraisablehook, _retry_swallowed_signal
    try:
        try:
            args = build_parser().parse_args(argv)
        except SystemExit as e:      # argparse already printed its message (or --version); usage errors are 2
            return int(e.code) if isinstance(e.code, int) else (0 if e.code is None else 2)
        return _dispatch(args)
    except InputError as e:
        print(f"insitu: {one_line(str(e))}", file=sys.stderr)
        return 2
    except BaseException as e:       # a signal may arrive wrapped (RuntimeError from __set_name__, SystemError)
        why = _signal_behind(e)
        if why is None:
            raise
        if isinstance(why, Terminated):
            print("insitu: terminated (SIGTERM)", file=sys.stderr)
            return 143
        print("insitu: interrupted", file=sys.stderr)
        return 130
    finally:
        sys.unraisablehook = hook
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
