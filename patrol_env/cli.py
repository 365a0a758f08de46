"""The patrol-env command line.

Subcommands defined here: ``info MAP`` and ``run``; help conventions and list arguments are
in :mod:`patrol_env.cliargs`.  Other modules add theirs through an
``add_parsers(subparsers)`` function: :mod:`patrol_env.study.cli` (``study``, ``report``,
``demo``) and :mod:`agents.cli` (``train``, ``evaluate``), when they are installed.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import sys
from typing import Any

from patrol_env.cliargs import ArgumentError, Parser, parse_ids, parse_set

PLUGINS = ("patrol_env.study.cli", "agents.cli")


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else str(v)
    return str(v)


def cmd_info(args: argparse.Namespace) -> int:
    from patrol_env.config import PatrolConfig
    from patrol_env.maps import resolve_map
    from patrol_env.maps.passages import narrow_edges

    g = resolve_map(args.map)
    s = g.summary()
    cfg = PatrolConfig().world
    lane = 3.0 * cfg.interference.costmap_robot_radius + cfg.motion.stage_radius  # docs/model.md
    narrow = narrow_edges(g, lane)
    if args.json:
        s["narrow_passages"] = [
            {"edge": [u, v], "width_m": w, "length_m": L} for u, v, w, L in narrow
        ]
        print(json.dumps({"name": g.name, **s}, default=float))
        return 0
    print(f"map            {g.name}")
    print(f"vertices       {s['vertices']}")
    print(f"edges          {s['edges']}")
    print(f"average degree {s['average_degree']:.3f}")
    print(f"total length   {s['total_edge_length_m']:.2f} m")
    print(f"diameter       {s['diameter_m']:.2f} m ({s['diameter_hops']} hops)")
    length = sum(r[3] for r in narrow)
    print(
        f"narrow passages {len(narrow)} edges ({length:.1f} m) narrower than {lane:.3f} m "
        f"(single-lane)"
    )
    for u, v, w, L in narrow:
        why = " (the straight line crosses a wall: a curved corridor)" if w == 0 else ""
        print(f"  {u:>4}-{v:<4} width {w:.2f} m, length {L:.1f} m{why}")
    if narrow:
        print(
            "  width: the free width along the straight line between the vertices in the map's "
            "occupancy image (docs/model.md, meetings in narrow passages)"
        )
    return 0


def summary_keys() -> tuple[str, ...]:
    """The keys ``patrol-env run`` prints: algorithm and seed, the registry's brief metrics
    (:data:`patrol_env.sim.registry.BRIEF`, in registry order), the wall time."""
    from patrol_env.sim.registry import BRIEF

    return ("algorithm", "seed", *BRIEF, "wall_time")


def print_summary(summary: dict[str, Any], file=None) -> None:
    """Aligned ``key value unit`` lines of the main summary figures (units from the metrics
    registry)."""
    from patrol_env.sim.registry import METRICS

    file = file or sys.stdout
    units = {k: m.unit for k, m in METRICS.items()}
    units["wall_time"] = "s"
    for k in summary_keys():
        if k in summary:
            unit = units.get(k, "")
            shown = f" {unit}" if unit and summary[k] is not None else ""
            print(f"{k:<34} {_fmt(summary[k])}{shown}", file=file)


def parse_vertices(text: str | None, flag: str = "--start-vertices") -> tuple[int, ...] | None:
    """A comma list of vertex ids (:func:`patrol_env.cliargs.parse_ids`)."""
    return parse_ids(text, flag)


def run_config(args: argparse.Namespace, action_mode: str):
    """The PatrolConfig of ``patrol-env run``: the defaults, or for ``--alg KIND:PATH`` the
    model's training config (``env_config.json``), then the flags given on top.  Returns the
    config and a note on where it came from."""
    from patrol_env.config import PatrolConfig

    # flat options: the flags are merged into the saved config in the user's option names
    base, note = PatrolConfig(), "PatrolConfig defaults"
    if ":" in args.alg:
        from agents.policy import model_paths, read_meta

        path = args.alg.split(":", 1)[1]
        saved = read_meta(path).get("patrol_config")
        if saved:
            base = PatrolConfig.from_dict(saved)
            note = f"the model's training config ({model_paths(path)[1]})"
    flags = {
        "map": args.map,
        "n_robots": args.robots,
        "noise": args.noise,
        "duration": args.duration,
        "start_vertices": parse_vertices(args.start_vertices),
        "anomalies": parse_vertices(args.anomalies, "--anomalies"),
        "fidelity": args.fidelity,
    }
    given = {k: v for k, v in flags.items() if v is not None}
    for k, v in parse_set(args.set).items():
        if k in given:
            raise ArgumentError(f"--set {k}=...: {k} is given twice")
        given[k] = flags[k] = v
    if "action_mode" in given:  # the algorithm's, not a choice of the command line
        if given.pop("action_mode") != action_mode:
            raise ArgumentError(
                f"--set action_mode={flags['action_mode']}: {args.alg} chooses goals with "
                f"action_mode={action_mode!r} (the algorithm sets it); drop this --set"
            )
    if ("map" in given or "n_robots" in given) and "start_vertices" not in given:
        given["start_vertices"] = None  # the saved ones belong to the saved map and team
    if "map" in given and "anomalies" not in given and base.anomalies != "random":
        given["anomalies"] = None
    shown = [k for k in given if flags.get(k) is not None]
    if shown:
        note += "; from the command line: " + ", ".join(shown)
    return base.replace(**given, action_mode=action_mode), note


def setup_lines(env, config, algorithm: str, note: str) -> list[tuple[str, str]]:
    """(label, value) lines of what ``patrol-env run`` ran (resolved start vertices and
    anomalies; every field beyond the usual ones that differs from its default, such as a
    fidelity setting, too)."""
    from dataclasses import fields

    from patrol_env.config import PatrolConfig

    # flat options: the lines show the config as the user wrote it, each by its option name

    u = env.unwrapped
    sim = u.sim

    def ids(vs) -> str:
        return ",".join(str(int(v)) for v in vs)

    lines = [
        ("config", note),
        ("algorithm", algorithm),
        ("map", f"{config.map} ({u.n_vertices} vertices)"),
        ("robots", f"{config.n_robots} (start vertices {ids(sim.start_vertices)})"),
        ("noise", f"{config.noise:g}"),
        (
            "anomalies",
            f"{ids(sim.anomalies) or 'none'}"
            + (" (random)" if config.anomalies == "random" else ""),
        ),
        ("comm_range / comm_timeout", f"{config.comm_range:g} m / {config.comm_timeout:g} s"),
        ("duration", f"{config.duration:g} s"),
    ]
    usual = {
        "map",
        "n_robots",
        "start_vertices",
        "anomalies",
        "noise",
        "comm_range",
        "comm_timeout",
        "duration",
        "action_mode",
        "record_series",
        "record_trajectories",
    }
    default = PatrolConfig()
    for f in fields(config):
        v = getattr(config, f.name)
        if f.name not in usual and (f.name == "fidelity" or v != getattr(default, f.name)):
            lines.append((f.name, _fmt(v)))
    return lines


def cmd_run(args: argparse.Namespace) -> int:
    """Run one episode of an algorithm and print the setup it ran and its summary."""
    from patrol_env.env import make
    from patrol_env.policies import resolve_policy
    from patrol_env.rollout import rollout

    if args.seed < 0:
        raise ArgumentError(f"--seed {args.seed}: must be a non-negative integer")
    policy = resolve_policy(args.alg)
    config, note = run_config(args, getattr(policy, "action_mode", "neighbors"))
    config = config.replace(**getattr(policy, "env_options", {}))  # e.g. a graph model's
    env = make(config.world.map, config=config)
    if args.animate:
        from patrol_env.render import record_episode

        summary = record_episode(
            env,
            policy,
            args.seed,
            args.animate,
            frames=args.frames,
            fps=args.fps,
            vertex_ids=args.vertex_ids,
            radio_range=args.radio_range,
            progress=not args.quiet,
        )
    else:
        summary = rollout(env, policy, seed=args.seed)
    summary["config"] = env.unwrapped.config.to_dict()
    if args.json:
        print(json.dumps(summary, default=float))
    else:
        for label, value in setup_lines(env, config, args.alg, note):
            print(f"{label:<34} {value}")
        print()
        print_summary(summary)
    if args.animate:
        print(
            f"animation: {args.animate} ({summary['render_time']:.1f} s of drawing and "
            "writing, not in wall_time)",
            file=sys.stderr,
        )
    return 0


DESCRIPTION = """\
Multi-robot patrol with collective anomaly perception: run episodes, studies and reports, and
train learned patrollers.

examples:
  patrol-env demo --out results/demo
  patrol-env run --alg CR --map office --robots 8 --noise 0.1 --seed 0
  patrol-env run --alg SEBS --animate episode.gif
  patrol-env study --alg RAND,CR,SEBS --noise 0,0.1 --seeds 5 --db results/x.sqlite
  patrol-env report results/x.sqlite --out results/x
"""


def build_parser() -> argparse.ArgumentParser:
    import patrol_env
    from patrol_env.config import FIDELITY_PRESETS

    p = Parser(prog="patrol-env", description=DESCRIPTION)
    p.add_argument("--version", action="version", version=f"patrol-env {patrol_env.__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    q = sub.add_parser(
        "info",
        help="print a map's vertices, edges, degree, length, diameter",
        description="Print a map's vertices, edges, degree, length, diameter.",
    )
    q.add_argument(
        "map",
        help="map name (built-in, or a packaged patrolling_sim map such as "
        "cumberland) or path of a .graph file",
    )
    q.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    q.set_defaults(func=cmd_info)
    r = sub.add_parser(
        "run",
        help="run one episode of an algorithm and print its summary",
        description="Run one episode of an algorithm and print the setup it ran "
        "and its summary.\n\nWith --alg KIND:PATH the model's "
        "training config is used; the flags given override it.",
    )
    r.add_argument(
        "--alg",
        default="RAND",
        help="baseline name (RAND, CR, ...) or KIND:PATH of a learned model (ppo:runs/x)",
    )
    r.add_argument(
        "--map",
        help="map name (e.g. office, cumberland) or .graph path "
        "(default: office, or the "
        "model's training map)",
    )
    r.add_argument("--robots", type=int, help="team size (default: 8, or the model's)")
    r.add_argument(
        "--noise", type=float, help="sensor flip probability (default: 0, or the model's)"
    )
    r.add_argument("--seed", type=int, default=0, help="episode seed (>= 0)")
    r.add_argument(
        "--duration", type=float, help="episode length in s (default: 3600, or the model's)"
    )
    r.add_argument(
        "--start-vertices", help="comma-separated, one per robot (default: the map's rule)"
    )
    r.add_argument(
        "--anomalies",
        help="comma-separated anomalous vertices (default: the vertex farthest from 0)",
    )
    r.add_argument(
        "--fidelity",
        choices=tuple(FIDELITY_PRESETS),
        help="the simulator preset (default: graph, or the model's)",
    )
    r.add_argument(
        "--set",
        action="append",
        metavar="FIELD=VALUE",
        help="any PatrolConfig field (lists as 30,0,12; repeat the flag for more)",
    )
    r.add_argument("--json", action="store_true", help="print the full summary as JSON")
    r.add_argument("--quiet", action="store_true", help="no progress bar (with --animate)")
    a = r.add_argument_group("animation")
    a.add_argument(
        "--animate",
        metavar="FILE",
        help="also write the episode as an animation: .gif (Pillow) or .mp4 (ffmpeg)",
    )
    a.add_argument("--frames", type=int, default=120, help="frames, evenly spaced in time")
    a.add_argument("--fps", type=int, default=10, help="frames per second of the animation")
    a.add_argument("--vertex-ids", action="store_true", help="label vertices with their ids")
    a.add_argument(
        "--radio-range",
        action="store_true",
        help="draw each robot's radio range (comm_range) as a circle",
    )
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


def _main(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    from patrol_env.config import UnknownOptionError

    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, UnknownOptionError) as e:  # MapError: a ValueError
        print(f"patrol-env {args.command}: error: {e}", file=sys.stderr)
        return 2


def main(argv: list[str] | None = None) -> int:
    """The ``patrol-env`` entry point: exit code 0, 2 on bad input, 141 when the reader of
    stdout went away (``patrol-env ... | head``: no traceback)."""
    try:
        rc = _main(argv)
        sys.stdout.flush()
        return rc
    except BrokenPipeError:
        # the reader closed the pipe: drop what is left to write and exit quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    raise SystemExit(main())
