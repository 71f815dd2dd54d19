"""The ``insitu`` command line.

Exit status: 0 done, 2 bad input (one message on stderr, no traceback),
3 no quasi-static state or accuracy missed, 4 numerical instability.
"""
import argparse
import json
import sys


class InputError(Exception):
    """Bad input on the command line or in a scene: exit status 2."""


def _int_list(text, name):
    try:
        values = [int(float(v)) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{name}: expected comma-separated whole numbers, got {text!r}") from None
    if not values or min(values) < 1:
        raise InputError(f"{name}: expected positive whole numbers, got {text!r}")
    return values


def _bench(args):
    import numba

    if args.name != "dem":
        raise InputError(f"bench: unknown benchmark {args.name!r} (available: dem)")
    sizes = _int_list(args.sizes, "--sizes")
    if args.threads is not None and not 1 <= args.threads <= numba.config.NUMBA_NUM_THREADS:
        raise InputError(f"--threads: expected 1..{numba.config.NUMBA_NUM_THREADS} "
                         f"(this machine's numba threads), got {args.threads}")
    if args.steps is not None and args.steps < 1:
        raise InputError(f"--steps: expected a positive number of steps, got {args.steps}")
    if args.repeat < 1:
        raise InputError(f"--repeat: expected a positive number of repetitions, got {args.repeat}")
    from dem.benchmark import bench_dem

    for n in sizes:
        print(json.dumps(bench_dem(n, steps=args.steps, threads=args.threads, repeat=args.repeat)),
              flush=True)
    return 0


def build_parser():
    p = argparse.ArgumentParser(prog="insitu", description=(
        "Virgin-stress installation in DEM subdomains of continuum rock models."))
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bench", help="run a benchmark, print one JSON object a line")
    b.add_argument("name", help="benchmark: dem")
    b.add_argument("--sizes", default="4000,16000,64000,256000", help="particle counts, comma-separated")
    b.add_argument("--steps", type=int, default=None, help="steps timed per size (default: ~3e7 particle-steps)")
    b.add_argument("--threads", type=int, default=None, help="numba threads (default: all cores)")
    b.add_argument("--repeat", type=int, default=3, help="timed repetitions, the fastest reported (default 3)")
    b.set_defaults(func=_bench)
    return p




def main(argv=None):
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:      # argparse already printed its message; usage errors are exit 2
        return int(e.code) if e.code is not None else 2
    try:
        return args.func(args)
    except InputError as e:
        print(f"insitu: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("insitu: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
