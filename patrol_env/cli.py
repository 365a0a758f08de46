"""The ``patrol-env`` command line.

Subcommands defined here: ``info MAP`` and ``run``.  Other modules add theirs through an
``add_parsers(subparsers)`` function: :mod:`patrol_env.study.cli` (``study``, ``report``,
``demo``) and :mod:`agents.cli` (``train``, ``evaluate``), when they are installed.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
from typing import Any

PLUGINS = ("patrol_env.study.cli", "agents.cli")


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else str(v)
    return str(v)


def cmd_info(args: argparse.Namespace) -> int:
    from patrol_env.maps import resolve_map

    g = resolve_map(args.map)
    s = g.summary()
    if args.json:
        print(json.dumps({"name": g.name, **s}, default=float))
        return 0
    print(f"map            {g.name}")
    print(f"vertices       {s['vertices']}")
    print(f"edges          {s['edges']}")
    print(f"average degree {s['average_degree']:.3f}")
    print(f"total length   {s['total_edge_length_m']:.2f} m")
    print(f"diameter       {s['diameter_m']:.2f} m ({s['diameter_hops']} hops)")
    return 0


SUMMARY_KEYS = (
    "algorithm", "seed", "time", "avg_idleness", "worst_idleness", "pooled_idleness_mean",
    "pooled_idleness_std", "time_avg_idleness", "vertices_not_revisited", "complete_cycles",
    "f_score", "f_score_quorum", "system_error", "time_avg_system_error", "consensus_time",
    "tp_consensus", "fp_consensus", "algebraic_connectivity", "algebraic_connectivity_normalized",
    "exchanges", "interference", "distance", "decisions", "wall_time",
)


def print_summary(summary: dict[str, Any], file=None) -> None:
    """Aligned ``key value`` lines of the main summary figures."""
    file = file or sys.stdout
    for k in SUMMARY_KEYS:
        if k in summary:
            print(f"{k:<34} {_fmt(summary[k])}", file=file)


def parse_vertices(text: str | None) -> tuple[int, ...] | None:
    if text is None:
        return None
    try:
        return tuple(int(x) for x in text.replace(",", " ").split())
    except ValueError:
        raise SystemExit(f"patrol-env: expected vertex ids like '30,0,12', got {text!r}") from None


def cmd_run(args: argparse.Namespace) -> int:
    from baselines import resolve_policy
    from patrol_env.env import make
    from patrol_env.rollout import rollout

    policy = resolve_policy(args.alg)
    options: dict[str, Any] = {"n_robots": args.robots, "noise": args.noise,
                               "duration": args.duration,
                               "action_mode": getattr(policy, "action_mode", "neighbors"),
                               **getattr(policy, "env_options", {})}
    if args.start_vertices:
        options["start_vertices"] = parse_vertices(args.start_vertices)
    if args.anomalies:
        options["anomalies"] = parse_vertices(args.anomalies)
    env = make(args.map, **options)
    summary = rollout(env, policy, seed=args.seed)
    summary["config"] = env.config.to_dict()
    if args.json:
        print(json.dumps(summary, default=float))
    else:
        print_summary(summary)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="patrol-env", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    q = sub.add_parser("info", help="print a map's vertices, edges, degree, length, diameter")
    q.add_argument("map", help="built-in map name or path of a .graph file")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_info)
    r = sub.add_parser("run", help="run one episode of an algorithm and print its summary")
    r.add_argument("--alg", default="RAND", help="baseline name (RAND, CR, ...) or ppo:PATH")
    r.add_argument("--map", default="office")
    r.add_argument("--robots", type=int, default=8)
    r.add_argument("--noise", type=float, default=0.0)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--duration", type=float, default=3600.0)
    r.add_argument("--start-vertices", help="comma-separated, one per robot")
    r.add_argument("--anomalies", help="comma-separated anomalous vertices")
    r.add_argument("--json", action="store_true", help="print the full summary as JSON")
    r.set_defaults(func=cmd_run)
    for name in PLUGINS:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name is not None and name.startswith(e.name):
                continue  # plugin not present in this installation
            raise
        mod.add_parsers(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from patrol_env.config import UnknownOptionError

    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, UnknownOptionError) as e:  # MapError: a ValueError
        print(f"patrol-env {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
