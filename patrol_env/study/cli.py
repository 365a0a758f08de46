"""``patrol-env study | report | export | demo``: the study subcommands (see docs/study.md).

::

    patrol-env study --preset reference --map cumberland \\
        --db results/ref.sqlite --workers 2 --report results/ref
    patrol-env study --alg RAND --alg CR --noise 0,0.1 --seeds 5 --set duration=600 --db x.sqlite
    patrol-env study --config study.toml --db x.sqlite --executor dask --scheduler tcp://h:8786
    patrol-env report results/ref.sqlite --out results/ref
    patrol-env export results/ref.sqlite --out results/ref.parquet
    patrol-env demo --out results/demo
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from patrol_env.cliargs import parse_seeds, parse_set, parse_value, split_names
from patrol_env.study.spec import PRESETS, StudyError, StudySpec, preset

__all__ = ["add_parsers", "parse_seeds", "parse_value", "spec_from_args"]


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.replace(" ", ",").split(",") if x)
    except ValueError:
        raise StudyError(f"expected numbers like '0,0.05,0.1', got {text!r}") from None


def _pair(text: str, flag: str) -> tuple[str, str]:
    if "=" not in text:
        raise StudyError(f"{flag} expects KEY=VALUE, got {text!r}")
    k, v = text.split("=", 1)
    return k.strip(), v


def _algorithms(values: list[str]) -> tuple[str, ...]:
    from patrol_env.policies import expand

    # baselines, groups (classic, perceptive, all, available) and KIND:PATH models, mixed
    return expand(split_names(values))


def spec_from_args(args: argparse.Namespace) -> StudySpec:
    """The study of the command line: a preset or TOML file, then the flags on top."""
    from patrol_env.study.spec import load_toml

    if args.preset and args.config:
        raise StudyError("use either --preset or --config, not both")
    if args.config:
        d = load_toml(args.config).to_dict()
    elif args.preset:
        d = preset(args.preset, **({"map": args.map} if args.map else {}))
    else:
        d = {"name": "study", "config": {}, "grid": {}}
    d.setdefault("grid", {})
    d.setdefault("config", {})
    grid, config = dict(d["grid"]), dict(d["config"])

    def fix(k: str, v: Any) -> None:
        grid.pop(k, None)
        config[k] = v

    def vary(k: str, vs: tuple) -> None:
        config.pop(k, None)
        grid[k] = vs

    if args.map and not args.preset:
        vary("map", tuple(split_names(args.map)))
    if args.noise is not None:
        vary("noise", _floats(args.noise))
    for flag, key in (
        ("robots", "n_robots"),
        ("duration", "duration"),
        ("comm_range", "comm_range"),
        ("comm_timeout", "comm_timeout"),
    ):
        if getattr(args, flag) is not None:
            fix(key, getattr(args, flag))
    for k, v in parse_set(args.set).items():
        fix(k, v)
    for k, vals in parse_set(args.grid, "--grid").items():
        vary(k, vals if isinstance(vals, tuple) else (vals,))
    d["grid"], d["config"] = grid, config
    if args.alg:
        d["algorithms"] = _algorithms(args.alg)
        d["params"] = {a: p for a, p in d.get("params", {}).items() if a in d["algorithms"]}
    for item in args.param or []:
        k, v = _pair(item, "--param")
        if "." not in k:
            raise StudyError(f"--param expects ALG.NAME=VALUE, got {item!r}")
        alg, name = k.rsplit(".", 1)
        d.setdefault("params", {}).setdefault(alg, {})[name] = parse_value(v)
    if args.seeds:
        d["seeds"] = parse_seeds(args.seeds)
    if args.trajectory_seeds is not None:
        try:
            d["trajectory_seeds"] = tuple(int(x) for x in args.trajectory_seeds.split(",") if x)
        except ValueError:
            raise StudyError(
                f"--trajectory-seeds: expected a comma list of seeds like 0,1, "
                f"got {args.trajectory_seeds!r}"
            ) from None
    if args.name:
        d["name"] = args.name
    return StudySpec.from_dict(d)


def _add_grid_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("study definition (flags override the preset / TOML file)")
    g.add_argument(
        "--preset",
        choices=PRESETS,
        help="a named study (reference and resilience run on cumberland unless --map is given)",
    )
    g.add_argument("--config", metavar="FILE.toml", help="study definition file")
    g.add_argument(
        "--name", help="study name stored with the results (default: study, or the preset's)"
    )
    g.add_argument(
        "--map",
        action="append",
        metavar="MAP[,MAP...]",
        help="map names or .graph paths, comma-separated and/or repeated, to vary",
    )
    g.add_argument(
        "--alg",
        action="append",
        metavar="A[,B...]",
        help="algorithms, comma-separated and/or repeated: baseline names, "
        "KIND:PATH of learned models (--alg CR,ppo:runs/x), or a group: "
        "'classic' (the ten classic algorithms), 'perceptive' (the four "
        "belief-aware policies), 'all' (classic + perceptive), 'available' "
        "(those that import here) (default: the preset's, else RAND)",
    )
    g.add_argument(
        "--noise",
        metavar="P[,P...]",
        help="noise levels, e.g. 0,0.05,0.1,0.2 (default: the preset's, else 0)",
    )
    g.add_argument(
        "--seeds",
        help="N (seeds 0..N-1), A-B (A..B) or a comma list (default: the preset's, else 0)",
    )
    g.add_argument("--robots", type=int, help="fix n_robots")
    g.add_argument("--duration", type=float, help="fix the episode length (s)")
    g.add_argument("--comm-range", type=float, help="fix comm_range (m)")
    g.add_argument("--comm-timeout", type=float, help="fix comm_timeout (s)")
    g.add_argument(
        "--set",
        action="append",
        metavar="FIELD=VALUE",
        help="fix any PatrolConfig field (lists as 30,0,12; pairs as failures=300:2,1100:4; "
        "repeat the flag for more)",
    )
    g.add_argument(
        "--grid",
        action="append",
        metavar="FIELD=V1,V2",
        help="vary any PatrolConfig field over values",
    )
    g.add_argument(
        "--param", action="append", metavar="ALG.NAME=VALUE", help="an algorithm parameter"
    )
    g.add_argument(
        "--trajectory-seeds",
        metavar="S[,S...]",
        help="comma list of the seeds whose runs keep trajectories (default: 0)",
    )


def _add_run_flags(
    p: argparse.ArgumentParser, db_required: bool, db_help: str = "results database (SQLite)"
) -> None:
    p.add_argument("--db", required=db_required, help=db_help)
    p.add_argument(
        "--workers", type=int, help="local processes (default: all cores; 1 runs in this process)"
    )
    p.add_argument(
        "--executor", choices=("local", "dask"), default="local", help="where the runs execute"
    )
    p.add_argument("--scheduler", help="Dask scheduler address (with --executor dask)")
    p.add_argument("--retry-failed", action="store_true", help="rerun runs stored as failed")
    p.add_argument(
        "--quiet", action="store_true", help="no progress bars (and study: no summary table)"
    )


def _run(spec: StudySpec, args: argparse.Namespace, db: str) -> int:
    from patrol_env.study.runner import run_study

    res = run_study(
        spec,
        db,
        workers=args.workers,
        executor=args.executor,
        scheduler=args.scheduler,
        quiet=args.quiet,
        retry_failed=args.retry_failed,
    )
    print(res.line(), file=sys.stderr)
    if res.interrupted:
        print("interrupted: re-run the same command to resume", file=sys.stderr)
        return 130
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    """Run (or resume) a study; optionally write its report and exports."""
    spec = spec_from_args(args)
    if args.dry_run:
        jobs = spec.jobs()
        print(
            f"study {spec.name!r}: {len(jobs)} jobs ({len(spec.algorithms)} algorithms x "
            f"{len(spec.combinations())} grid points"
            f"{f' (with {len(spec.conditions)} conditions)' if spec.conditions else ''} x "
            f"{len(spec.seeds)} seeds); valid"
        )
        return 0
    rc = _run(spec, args, args.db)
    if rc == 0 and not args.quiet:
        from patrol_env.study.report import summary_text

        print(summary_text(args.db, study=spec.name))
    if rc == 0 and args.report:
        from patrol_env.study.report import write_report

        out = write_report(args.db, args.report, study=spec.name, progress=not args.quiet)
        print(f"report: {out['html']}", file=sys.stderr)
    if rc == 0:
        from patrol_env.study.store import export

        for path in args.export or []:
            print(f"exported {export(args.db, path, study=spec.name)}", file=sys.stderr)
    _tidy(args.db)
    return rc


def _tidy(db: str) -> None:
    """Close the database from a writing connection, so that SQLite removes the ``-wal`` and
    ``-shm`` files the report's read-only connection left beside it."""
    from patrol_env.study.store import ResultStore

    if Path(db).is_file():
        ResultStore(db).close()


def cmd_report(args: argparse.Namespace) -> int:
    """Write the Markdown/HTML report of a results database or export."""
    from patrol_env.study.report import summary_text, write_report

    out = write_report(
        args.results,
        args.out,
        study=args.study,
        run=args.run,
        window=None if args.window == 0 else args.window,
        progress=not args.quiet,
    )
    if not args.quiet:
        print(summary_text(args.results, study=args.study))
    for note in out["notes"]:
        print(f"note: {note}", file=sys.stderr)
    print(
        f"report: {out['markdown']} and {out['html']} ({len(out['figures'])} figures)",
        file=sys.stderr,
    )
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """Export one row per run to CSV or Parquet, to the file given as --out."""
    from patrol_env.study.store import export

    if args.out and args.old_out:
        raise StudyError(
            f"export: give the file once, as --out (got {args.old_out!r} and --out {args.out!r})"
        )
    if not (args.out or args.old_out):
        raise StudyError("export: give the file to write with --out FILE (.csv or .parquet)")
    if args.old_out:
        print(
            f"patrol-env export: note: the positional file is deprecated; use --out {args.old_out}",
            file=sys.stderr,
        )
    path = export(args.db, args.out or args.old_out, study=args.study)
    print(f"wrote {path}", file=sys.stderr)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """A short study on the built-in map, its summary table and report."""
    from patrol_env.study.report import summary_text, write_report

    d = preset("demo", map=args.map)
    if args.seeds:
        d["seeds"] = parse_seeds(args.seeds)
    for k, v in parse_set(args.set).items():
        d.setdefault("grid", {}).pop(k, None)
        d.setdefault("config", {})[k] = v
    spec = StudySpec.from_dict(d)
    out = Path(args.out)
    db = args.db or str(out / "demo.sqlite")
    if not args.quiet:
        print(
            f"demo: {', '.join(spec.algorithms)} on {args.map}, noise "
            f"{', '.join(f'{p:g}' for p in spec.grid['noise'])}, {len(spec.seeds)} seeds, "
            f"{spec.config['duration']:g} s",
            file=sys.stderr,
        )
    rc = _run(spec, args, db)
    if rc:
        return rc
    print(summary_text(db, study=spec.name))
    rep = write_report(db, out, study=spec.name, progress=not args.quiet)
    _tidy(db)
    print(f"report: {rep['html']}", file=sys.stderr)
    return 0


def add_parsers(sub: Any) -> None:
    """Add ``study``, ``report``, ``export`` and ``demo`` to the ``patrol-env`` subparsers."""
    s = sub.add_parser(
        "study",
        help="run or resume a grid of episodes into a results database",
        description=cmd_study.__doc__,
    )
    _add_grid_flags(s)
    _add_run_flags(
        s, db_required=False, db_help="results database (SQLite); required unless --dry-run"
    )
    s.add_argument("--report", metavar="DIR", help="write the report here when finished")
    s.add_argument(
        "--export",
        action="append",
        metavar="FILE",
        help="also export the study's rows (.csv or .parquet; repeatable)",
    )
    s.add_argument("--dry-run", action="store_true", help="validate and count jobs only")
    s.set_defaults(func=_needs_db(cmd_study))
    r = sub.add_parser(
        "report",
        help="Markdown + HTML report with figures of a study",
        description=cmd_report.__doc__,
    )
    r.add_argument("results", help="results database (.sqlite) or a .csv/.parquet export")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--study", help="only the runs of this study (default: every run)")
    r.add_argument(
        "--run",
        help="job id (prefix) of the trajectory/network run (default: "
        "lowest seed, first algorithm, lowest noise)",
    )
    r.add_argument(
        "--window",
        type=float,
        default=300.0,
        help="seconds of trajectory drawn (0: the whole episode)",
    )
    r.add_argument("--quiet", action="store_true", help="do not print the tables; no progress bar")
    r.set_defaults(func=cmd_report)
    e = sub.add_parser(
        "export", help="export study results to CSV or Parquet", description=cmd_export.__doc__
    )
    e.add_argument("db", help="results database (.sqlite)")
    e.add_argument("old_out", nargs="?", metavar="FILE", help=argparse.SUPPRESS)
    e.add_argument("--out", help="file to write, ending in .csv or .parquet (required)")
    e.add_argument("--study", help="only the runs of this study (default: every run)")
    e.set_defaults(func=cmd_export)
    d = sub.add_parser(
        "demo",
        help="a short study on the default map: table + report",
        description=cmd_demo.__doc__,
    )
    d.add_argument("--out", default="results/demo", help="report directory")
    d.add_argument(
        "--map", default="office", help="map name (e.g. office, cumberland) or .graph path"
    )
    d.add_argument("--seeds", help="N (seeds 0..N-1), A-B or a comma list (default: 3, seeds 0..2)")
    d.add_argument(
        "--set",
        action="append",
        metavar="FIELD=VALUE",
        help="fix any PatrolConfig field, as in study (repeat the flag for more)",
    )
    _add_run_flags(
        d, db_required=False, db_help="results database (SQLite) (default: OUT/demo.sqlite)"
    )
    d.set_defaults(func=cmd_demo)


def _needs_db(fn):
    def run(args: argparse.Namespace) -> int:
        if not args.db and not args.dry_run:
            raise StudyError("patrol-env study needs --db PATH (the results database)")
        return fn(args)

    run.__doc__ = fn.__doc__
    return run
