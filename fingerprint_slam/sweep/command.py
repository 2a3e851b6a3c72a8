"""``fpslam sweep SPEC.toml --out DIR``: the sub-command (registered by :mod:`fingerprint_
slam.cli`)."""

from __future__ import annotations

import argparse
import os
import re
import sys
import textwrap

from bayesprog.errors import DomainError
from fingerprint_slam.sweep import spec as spec_module

__all__ = ["add_sweep_command"]

_DESCRIPTION = (
    "Run every cell of the spec's grid (jobs x worlds/logs/experiments x override "
    "combinations x seeds) as dask.distributed tasks: on a local cluster of --workers "
    "processes, or on --scheduler's cluster.  Each cell's result is written as it finishes "
    "to DIR/cells/<cell-id>.json and DIR/cells.csv (a rerun skips the finished cells); a "
    "cell whose job raises or whose worker dies is retried once, then recorded as "
    "DIR/cells/<cell-id>.failed.json (exit status 1).  At the end: DIR/summary.csv (mean, "
    "std and 95 % t interval over seeds per grid point), summary.md and summary.png; "
    "DIR/spec.toml repeats the spec."
)


def _workers(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be >= 1")
    return value


def _plain(doc: str) -> str:
    """A docstring without its reST markup, for the terminal."""
    doc = re.sub(r":[a-z]+:`(~?)([^`]+)`",
                 lambda m: m.group(2).rsplit(".", 1)[-1] if m.group(1) else m.group(2), doc)
    return doc.replace("``", "").replace("::\n", ":\n")


def _cmd_sweep(args: argparse.Namespace) -> int:
    from fingerprint_slam.sweep.run import run_sweep
    from fingerprint_slam.sweep.spec import EXAMPLE_SPEC, load_spec

    if args.example:
        sys.stdout.write(EXAMPLE_SPEC)
        return 0
    if args.spec is None or args.out is None:
        raise DomainError("give SPEC and --out DIR (or --example for a spec to start from)")
    # like ``python -m``: a user's job module in the current folder can be imported, here
    # and in the local cluster's workers (which start with this process's sys.path)
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    spec = load_spec(args.spec)
    result = run_sweep(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                       serial=args.serial, progress=not args.no_progress, echo=print)
    print(f"wrote {args.out}/cells.csv, summary.csv, summary.md and summary.png")
    for record in result.failed:
        print(f"failed: {record['id']} after {record['attempts']} attempts: "
              f"{record['error']} (see {args.out}/cells/{record['id']}.failed.json)",
              file=sys.stderr)
    return 1 if result.failed else 0


def add_sweep_command(sub: argparse._SubParsersAction) -> None:
    """Add ``sweep`` to the sub-commands ``sub`` of ``fpslam``."""
    p = sub.add_parser(
        "sweep",
        help="run a grid of missions, experiments or log evaluations over seeds on dask",
        description=textwrap.fill(_DESCRIPTION, width=88, break_on_hyphens=False),
        epilog="The spec, a TOML file (fingerprint_slam.sweep.spec):\n"
        + _plain((spec_module.__doc__ or "").split("\n", 2)[-1]),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("spec", nargs="?", metavar="SPEC", help="the sweep spec (TOML; see below)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="the sweep's folder (created; a rerun into it runs what is missing)")
    p.add_argument("--example", action="store_true",
                   help="print a small spec (a 2 x 2 grid, about a minute on 2 cores) and exit")
    p.add_argument("--workers", type=_workers, default=None,
                   help="worker processes of the local cluster, 1 thread each (default: the "
                   "CPU count)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="run on the existing dask cluster of this scheduler "
                       "(e.g. tcp://host:8786) instead of a local one")
    where.add_argument("--serial", action="store_true",
                       help="run the cells one after the other in this process, without dask")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_sweep)
