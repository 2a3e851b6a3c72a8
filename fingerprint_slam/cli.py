"""The ``fpslam`` command line: one entry point, a subcommand per job, ``--help`` on each."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

__all__ = ["build_parser", "main"]


def _cmd_programs(args: argparse.Namespace) -> int:
    from programs import registry

    for entry in registry.entries():
        print(f"{entry.name}  ({entry.reference})")
        print(f"    {entry.build().decomposition_string()}")
        if args.verbose:
            print(f"    {entry.summary}")
    return 0


def _cmd_experiment(args: argparse.Namespace) -> int:
    from fingerprint_slam.experiments import EXPERIMENTS, run_experiment

    if args.name not in EXPERIMENTS:
        print(f"unknown experiment {args.name!r}; choose one of: {', '.join(EXPERIMENTS)}",
              file=sys.stderr)
        return 2
    paths = run_experiment(args.name, seed=args.seed, out=args.out, quick=args.quick)
    for kind, path in paths.items():
        print(f"wrote {kind}: {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``fpslam`` with all its subcommands."""
    parser = argparse.ArgumentParser(
        prog="fpslam",
        description="Bayesian Programs and topological SLAM with fingerprints of places.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser(
        "programs",
        help="list the Bayesian Programs of the thesis with their decompositions",
        description="List the registered Bayesian Programs, each with its decomposition of the "
        "joint distribution in the thesis's notation.",
    )
    p.add_argument("-v", "--verbose", action="store_true",
                   help="also print what each program is for")
    p.set_defaults(func=_cmd_programs)

    p = sub.add_parser(
        "experiment",
        help="regenerate one of the thesis's result tables",
        description="Run one reproduction experiment and write NAME.md, NAME.csv and NAME.json "
        "under --out.",
    )
    p.add_argument("name", metavar="NAME",
                   help="the table to reproduce: table4.1, table4.7, table5.1, table5.2, table5.3")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of every random choice of the experiment (default 0)")
    p.add_argument("--out", default="results",
                   help="folder the tables are written to (created if needed; default ./results)")
    p.add_argument("--quick", action="store_true",
                   help="small sizes for a smoke run (what the tests use); the figures are noisier")
    p.set_defaults(func=_cmd_experiment)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``fpslam`` with ``argv`` (default: the process arguments); returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
