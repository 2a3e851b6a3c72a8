"""The ``fpslam`` command line: one entry point, a subcommand per job, ``--help`` on each.

A bad argument or input prints one line to stderr, ``fpslam COMMAND: error: ...`` naming
what is wrong (the allowed values, the file and line), and exits with status 2; ``--debug``
shows the traceback instead.  A command writes its output folder only once its work is done.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path

__all__ = ["build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (no usage block)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} must be >= 0")
    return value


def _count(text: str) -> int:
    return _seed(text)


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{value} must lie in [0, 1]")
    return value


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{value} must be a positive number")
    return value


def _world(text: str) -> str:
    from fingerprint_slam.sim.world import BUILTIN_WORLDS

    if text in BUILTIN_WORLDS or Path(text).is_file():
        return text
    raise argparse.ArgumentTypeError(f"{text!r} is neither a built-in world "
                                     f"({', '.join(BUILTIN_WORLDS)}) nor a world file")


def _existing(text: str) -> str:
    if not Path(text).is_file():
        raise argparse.ArgumentTypeError(f"{text}: no such file")
    return text


def _check_part(args: argparse.Namespace) -> None:
    from bayesprog.errors import DomainError

    if not args.start < args.stop:
        raise DomainError(f"--start {args.start} must be below --stop {args.stop}")


def _cmd_programs(args: argparse.Namespace) -> int:
    from fingerprint_slam import registry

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


def _mission_config(args: argparse.Namespace):
    """The mission's configuration: the defaults, then ``--config``, then the flags given."""
    from dataclasses import replace

    from fingerprint_slam.mission import MissionConfig, PlaceConfig, load_config

    config = MissionConfig() if args.config is None else load_config(args.config)
    top = {k: v for k, v in (("world", args.world), ("seed", args.seed)) if v is not None}
    if args.quick:
        top["quick"] = True
    if args.laser_only:
        top["camera"] = False
    if args.realism is not None:
        from fingerprint_slam.sim.realism import REALISM_PRESETS

        top["realism"] = REALISM_PRESETS[args.realism]
    evaluation = {k: v for k, v in (("paths", args.paths), ("min_path_length_m", args.min_length),
                                    ("kidnappings", args.kidnappings)) if v is not None}
    slam = config.slam
    calibration = config.calibration
    if args.theta is not None:
        slam = replace(slam, mapping=replace(slam.mapping, theta=args.theta))
        calibration = replace(calibration, theta=False)
    if args.place_model is not None:
        slam = replace(slam, place=PlaceConfig(args.place_model))
    return replace(config, **top, slam=slam, calibration=calibration,
                   evaluation=replace(config.evaluation, **evaluation))


def _cmd_mission(args: argparse.Namespace) -> int:
    from fingerprint_slam.mission import run_mission

    config = _mission_config(args)
    report = run_mission(config, args.out, progress=not args.no_progress)
    print(f"wrote {args.out}/report.md, report.json, map.json and the pictures")
    for key in ("nodes", "rooms_visited", "rooms_recognised", "localization_success",
                "localization_success_lenient", "ga_only_success", "ga_only_success_lenient",
                "kidnappings_recovered", "kidnappings", "loop_closures_detected",
                "loop_closures", "false_merges", "mean_step_ms"):
        print(f"  {key}: {report[key]}")
    return 0


def _cmd_map(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from fingerprint_slam.mission import LOG_SLAM, map_log

    slam = LOG_SLAM[args.place_model]
    if args.theta is not None:
        slam = replace(slam, mapping=replace(slam.mapping, theta=args.theta))
    summary = map_log(args.log, args.out, slam=slam, start=args.start, stop=args.stop,
                      seed=args.seed, loops=args.loops, progress=not args.no_progress)
    print(f"wrote {args.out}: {summary['nodes']} nodes, {summary['edges']} edges, "
          f"{summary['loops_closed']} loops closed, from {summary['readings']} fingerprints "
          f"over {summary['distance_m']} m")
    return 0


def _cmd_localize(args: argparse.Namespace) -> int:
    from fingerprint_slam.io.mapfile import load_map
    from fingerprint_slam.mission import localize_log

    topomap = load_map(args.map)
    report = localize_log(args.log, topomap, args.out, start=args.start, stop=args.stop,
                          seed=args.seed, progress=not args.no_progress)
    print(f"wrote {args.out}/report.md and report.json: localization_success "
          f"{report['localization_success']:.3f} over {report['readings']} fingerprints")
    return 0


def _cmd_evaluate_log(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from fingerprint_slam.mission import LOG_SLAM
    from fingerprint_slam.mission.config import load_config
    from fingerprint_slam.mission.log_eval import LogConfig, evaluate_log

    config = LogConfig() if args.config is None else load_config(args.config, cls=LogConfig)
    changes = {}
    if args.place_model is not None:
        changes["slam"] = LOG_SLAM[args.place_model]
        changes["compare"] = tuple(m for m in LOG_SLAM if m != args.place_model)
    for key in ("split", "seed"):
        if getattr(args, key) is not None:
            changes[key] = getattr(args, key)
    if args.no_compare:
        changes["compare"] = ()
    config = replace(config, **changes)
    report = evaluate_log(args.log, args.out, config, progress=not args.no_progress)
    print(f"wrote {args.out}/report.md, report.json, config.toml and the pictures")
    for key in ("coverage", "chance", "success_localizable", "success_same_half",
                "descriptor_only_success", "loop_recall_at_99", "loop_recall_at_100",
                "map_nodes", "loops_closed", "false_merges", "mean_step_ms"):
        print(f"  {key}: {report[key]}")
    return 0


def _log_part(p: argparse.ArgumentParser) -> None:
    p.add_argument("--start", type=_fraction, default=0.0,
                   help="use the log from this fraction of its scans on (default 0)")
    p.add_argument("--stop", type=_fraction, default=1.0,
                   help="use the log up to this fraction of its scans (default 1; 0.5 is the "
                   "first half)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``fpslam`` with all its subcommands."""
    parser = _Parser(
        prog="fpslam",
        description="Bayesian Programs and topological SLAM with fingerprints of places.",
    )
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an error instead of one line")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)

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

    p = sub.add_parser(
        "mission",
        help="run a whole simulated SLAM mission and write its report",
        description="Explore a simulated world, build its topological map automatically "
        "(with loop closing), then localize globally on new paths with kidnappings, updating "
        "the map; compare POMDP, stability mode and route consistency. Writes "
        "DIR/report.md, DIR/report.json, DIR/map.json and pictures (map.png, belief.png, "
        "entropy.png, fingerprints.png).",
    )
    p.add_argument("--config", default=None, metavar="TOML",
                   help="a configuration file (the tree of fingerprint_slam.mission.config; "
                   "a mission's config.toml repeats it); the flags below override it")
    p.add_argument("--world", default=None, type=_world,
                   help="a built-in world (office, symmetric, campus) or a world-file path "
                   "(default office)")
    p.add_argument("--seed", type=_seed, default=None,
                   help="seed of every random choice: noise, paths, kidnappings (default 0)")
    p.add_argument("--place-model", default=None, metavar="NAME",
                   help="the place model: 'fingerprint' (default) or 'package.module:Name'")
    p.add_argument("--out", default="mission",
                   help="folder the report is written to (created if needed; default ./mission)")
    p.add_argument("--quick", action="store_true",
                   help="small sizes (4 regions explored, 2 paths of 6 m, 1 kidnapping): a "
                   "smoke run, what the tests use")
    p.add_argument("--paths", type=_count, default=None,
                   help="number of localization paths (default 10, quick 2)")
    p.add_argument("--min-length", type=_positive, default=None,
                   help="shortest localization path in metres (default 25, quick 6)")
    p.add_argument("--kidnappings", type=_count, default=None,
                   help="paths with a kidnapping, at most one each (default 7, quick 1)")
    p.add_argument("--theta", type=float, default=None,
                   help="map-building threshold θ (default: calibrated on the first 5 m)")
    p.add_argument("--laser-only", action="store_true",
                   help="fingerprints from the laser alone (no camera)")
    p.add_argument("--realism", default=None, choices=("clean", "realistic"),
                   help="the simulated building's realism preset: clutter, people, lighting, "
                   "wheel slip (default: the configuration's, realistic)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_mission)

    p = sub.add_parser(
        "map",
        help="build a topological map from a real CARMEN log (laser-only fingerprints)",
        description="Read a CARMEN log, take a laser-only fingerprint every 15 cm of the "
        "logged trajectory, build the map off-line (or with loop closing, --loops) and save "
        "it (JSON, versioned, written atomically). The logged poses are kept in the nodes as "
        "ground truth.",
    )
    p.add_argument("log", metavar="LOG", type=_existing, help="the CARMEN log (plain or .gz)")
    p.add_argument("--out", required=True, metavar="MAP", help="the map file to write")
    _log_part(p)
    p.add_argument("--theta", type=float, default=None,
                   help="map-building threshold θ (default: the calibrated laser-only default)")
    p.add_argument("--loops", action="store_true",
                   help="map with loop closing by the localizer (default: off-line mapping)")
    p.add_argument("--place-model", default="laser-submap", choices=("laser-submap",
                                                                      "fingerprint"),
                   help="the place model (default laser-submap; fingerprint: the thesis's, "
                   "laser-only)")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the odometry noise (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_map)

    p = sub.add_parser(
        "localize",
        help="localize a CARMEN log against a saved map",
        description="Global localization of a log's laser-only fingerprints on a map saved "
        "by 'fpslam map'; ground truth is the map node nearest to the logged pose. Writes "
        "DIR/report.json (with localization_success), DIR/report.md and pictures.",
    )
    p.add_argument("log", metavar="LOG", type=_existing, help="the CARMEN log (plain or .gz)")
    p.add_argument("--map", required=True, metavar="MAP", type=_existing,
                   help="the map file ('fpslam map')")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the report")
    _log_part(p)
    p.add_argument("--seed", type=_seed, default=1, help="seed of the odometry noise (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_localize)

    p = sub.add_parser(
        "evaluate-log",
        help="evaluate localization, loop closure and mapping on a real CARMEN log",
        description="The same protocol for every log: the first part of the log maps, the "
        "rest localizes (coverage, chance, success on the localizable steps, the place "
        "model alone, the mapped part again); all-vs-all loop closure (recall at 99 % and "
        "100 % precision); the map of the whole log with loop closing (nodes, loops, false "
        "merges). The place models side by side. Writes DIR/report.md, report.json, "
        "config.toml and pictures.",
    )
    p.add_argument("log", metavar="LOG", type=_existing, help="the CARMEN log (plain or .gz)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the report")
    p.add_argument("--config", default=None, metavar="TOML",
                   help="a configuration file (the tree of LogConfig; a report's config.toml "
                   "repeats it)")
    p.add_argument("--place-model", default=None, choices=("laser-submap", "fingerprint"),
                   help="the primary place model (default laser-submap); the other is "
                   "compared")
    p.add_argument("--no-compare", action="store_true",
                   help="evaluate the primary place model only")
    p.add_argument("--split", type=_fraction, default=None,
                   help="the share of the readings that maps (default 0.5)")
    p.add_argument("--seed", type=_seed, default=None, help="seed of the odometry noise "
                   "(default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_evaluate_log)

    from fingerprint_slam.sweep.command import add_sweep_command

    add_sweep_command(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``fpslam`` with ``argv`` (default: the process arguments); returns the exit code:
    0, or 2 for a bad argument or input (one line on stderr, see the module docstring)."""
    from bayesprog.errors import BayesProgError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if hasattr(args, "start"):
            _check_part(args)
        return int(args.func(args) or 0)
    except (BayesProgError, OSError) as error:
        if args.debug:
            traceback.print_exc()
        else:
            print(f"fpslam {args.command}: error: {_one_line(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"fpslam {args.command}: interrupted", file=sys.stderr)
        return 130


def _one_line(error: BaseException) -> str:
    if isinstance(error, OSError) and error.filename is not None:
        return f"{error.filename}: {error.strerror or error}"
    return " ".join(str(error).split())


if __name__ == "__main__":
    raise SystemExit(main())
