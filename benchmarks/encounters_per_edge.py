"""Scripted encounters per edge: bodies under navground against the event simulator's rule.

    python benchmarks/encounters_per_edge.py [--maps cumberland,broughton] [--seeds 5]
        [--fidelity ros] [--kinds head_on,following] [--edges 0-2,4-6] [--json rows.jsonl]
        [--events-set lane_widths=plans] [--backends events,navground]
    python benchmarks/encounters_per_edge.py --table rows.jsonl [--excess]

Per undirected edge (u, v) of each map, two scripted encounters of two robots, each run under
``backend="events"`` (the event simulator's meeting rules of the preset: the interference
rule, ``blocking="yield"``, the single-lane rules and move_base's recovery cycle, docs/model.md,
"Meetings in narrow passages") and ``backend="navground"`` (bodies), the same script, seeds
0..k-1:

- **head-on**: robot 0 starts at u and is sent to v, robot 1 starts at v and is sent to u, at
  the same time;
- **following**: robot 0 (the leader) starts at u and is sent on through v to x (a neighbour
  of v whose shortest route from u passes v, the straightest), robot 1 (the follower) starts
  at w (a neighbour of u whose shortest route to v passes u, the straightest) and is sent to v.
  The leader departs ``(L(w, u) - FOLLOW_GAP) / speed`` seconds after the follower, so that the
  follower, at full speed when the leader sets off from rest, comes up behind it (the leader is
  slower while it accelerates; the interference rule then stops the follower); an edge with a
  dead end at u or v in both directions has no following encounter.

Each robot's first departure also waits its start jitter, ``U(0, START_JITTER)`` per robot
drawn from the seed (the reference presets' ``start_jitter``; :func:`scenario` is a pure
function of the graph, the edge, the kind and the seed).  A robot that abandons its leg is
sent to the same goal again (a persistent policy).A robot that reaches its goal goes
on at once to the neighbour of its goal straightest ahead (back along its way only from a dead
end), as a patrolling robot leaves the vertex it reached; that leg is not measured.
The **delay** of an encounter is the sum over its two robots of the time from departure to
arrival minus the same robot's travel time alone on the same route (one robot, same backend);
a robot that has not arrived ``HORIZON`` s after the start (the reference monitor's
``DEAD_ROBOT_TIME``) is counted as deadlocked, with the delay up to the horizon.  The table
per map gives per edge and kind the mean ± one standard deviation over the seeds under both
backends and whether they differ beyond the seeds' spread (the two seeds' ranges, min to max,
do not overlap).  ``--events-set name=value,...`` runs the event simulator with those
options on top of the preset (e.g. ``lane_widths=plans``); ``--backends events`` runs only it
(the table then needs the navground rows of an earlier run: ``--table a.jsonl,b.jsonl``).
Needs the optional extra ``nav``.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from dataclasses import dataclass

import numpy as np

#: a robot not at its goal this long after the start is deadlocked (monitor.cpp DEAD_ROBOT_TIME)
HORIZON = 300.0
#: each robot's first departure waits U(0, START_JITTER) s (the reference presets' start_jitter)
START_JITTER = 1.0
#: the follower is about this far (m) behind the leader once both are at full speed
FOLLOW_GAP = 1.5
KINDS = ("head_on", "following")


@dataclass(frozen=True)
class Scenario:
    """Two robots' start vertices, goals and first waits (s) for one encounter."""

    kind: str
    edge: tuple[int, int]
    starts: tuple[int, int]
    goals: tuple[int, int]
    waits: tuple[float, float]


def _straightest(graph, a: int, b: int, options: list[int]) -> int | None:
    """Of ``options`` (vertices c), the one whose direction b -> c turns least from a -> b."""
    if not options:
        return None
    pa, pb = np.asarray(graph.pos[a], float), np.asarray(graph.pos[b], float)
    d0 = math.atan2(*(pb - pa)[::-1])

    def turn(c: int) -> tuple[float, int]:
        d1 = math.atan2(*(np.asarray(graph.pos[c], float) - pb)[::-1])
        return (abs((d1 - d0 + math.pi) % (2.0 * math.pi) - math.pi), c)

    return min(options, key=turn)


def _through(graph, a: int, b: int, c: int) -> bool:
    """Whether the shortest route a -> c is a -> b -> c (within a micrometre)."""
    return abs(graph.dist[a, c] - graph.cost[a, b] - graph.cost[b, c]) < 1e-6


def follow_ends(graph, u: int, v: int) -> tuple[int, int] | None:
    """(w, x) of the following encounter on u -> v (module docstring), or None."""
    ws = [int(w) for w in graph.neighbors[u] if w != v and _through(graph, int(w), u, v)]
    xs = [int(x) for x in graph.neighbors[v] if x != u and _through(graph, u, v, int(x))]
    w = _straightest(graph, v, u, ws)  # the edge w -> u seen backwards from v
    x = _straightest(graph, u, v, xs)
    return None if w is None or x is None else (w, x)


def scenario(graph, edge: tuple[int, int], kind: str, seed: int, speed: float = 1.0):
    """The encounter ``kind`` on ``edge`` for ``seed`` (module docstring), or None when the
    edge has none (following with dead ends)."""
    u, v = edge
    jitter = np.random.default_rng(seed).uniform(0.0, START_JITTER, 2)
    if kind == "head_on":
        return Scenario(kind, edge, (u, v), (v, u), (float(jitter[0]), float(jitter[1])))
    if kind != "following":
        raise ValueError(f"unknown encounter kind {kind!r} (one of {', '.join(KINDS)})")
    for a, b in ((u, v), (v, u)):
        ends = follow_ends(graph, a, b)
        if ends is not None:
            w, x = ends
            hold = max(0.0, (float(graph.cost[w, a]) - FOLLOW_GAP) / speed)
            return Scenario(kind, edge, (a, w), (x, b), (hold + float(jitter[0]), float(jitter[1])))
    return None


def make_sim(graph, backend: str, n: int, fidelity: str = "ros", **overrides):
    """A simulator of ``n`` robots for the scripted runs (no start jitter: the scenario's waits
    carry it; the episode ends at ``HORIZON``)."""
    from patrol_env.config import PatrolConfig
    from patrol_env.sim.core import PatrolSim

    opts = dict(
        n_robots=n,
        fidelity=fidelity,
        backend=backend,
        start_jitter=0.0,
        duration=HORIZON,
        anomalies=(0,),
        action_mode="any",
    )
    opts.update(overrides)
    cfg = PatrolConfig(**opts)
    return PatrolSim(graph, cfg.world, tuple(range(n)), (0,))


def onward(graph, before: int, goal: int) -> int:
    """Where a robot that came from ``before`` and reached ``goal`` goes on to: the neighbour
    of ``goal`` straightest ahead, ``before`` only when ``goal`` is a dead end."""
    ahead = [int(c) for c in graph.neighbors[goal] if c != before]
    return _straightest(graph, before, goal, ahead) if ahead else before


def play(sim, starts, goals, waits) -> dict:
    """Run one scripted episode: each robot departs after its wait for its goal, resends it
    after an abandoned leg, and goes on (:func:`onward`) once there.  Per robot: departure
    wait, arrival time (None: not there by the horizon), legs abandoned."""
    n = len(starts)
    graph = sim.graph
    # (vertex before, vertex reached) of each robot's last arrival
    last = [(int(graph.next_hop[g, s]), int(g)) for s, g in zip(starts, goals)]
    sim.place(tuple(starts), (0,))
    sim.reset(np.random.default_rng(0))
    arrived: list[float | None] = [None] * n
    abandons = [0] * n
    for i in range(n):
        sim.wait(i, float(waits[i]))
        sim.decide(i, int(goals[i]))
    while not sim.done:
        sim.advance()
        for i in list(sim.pending):
            if arrived[i] is None and not sim.abandoned[i] and sim.vertex[i] == goals[i]:
                arrived[i] = float(sim.now)
            if arrived[i] is None:
                abandons[i] += 1
                sim.decide(i, int(goals[i]))
            else:  # going on: from the vertex reached, away from the one before it
                at = int(sim.vertex[i])
                if not sim.abandoned[i] and at != last[i][1]:
                    last[i] = (last[i][1], at)
                sim.decide(i, onward(graph, *last[i]))
        if all(a is not None for a in arrived):
            break
    return {"waits": list(waits), "arrived": arrived, "abandoned": abandons}


class Runner:
    """The scripted runs on one map under one backend, with each route's solo time cached."""

    def __init__(self, graph, backend: str, fidelity: str = "ros", **overrides) -> None:
        self.graph, self.backend = graph, backend
        self.pair = make_sim(graph, backend, 2, fidelity, **overrides)
        self.one = make_sim(graph, backend, 1, fidelity, **overrides)
        self._solo: dict[tuple[int, int], float] = {}

    def solo(self, a: int, b: int) -> float:
        """Travel time (s) of one robot alone from rest at a to b, departing at once."""
        if (a, b) not in self._solo:
            r = play(self.one, (a,), (b,), (0.0,))
            t = r["arrived"][0]
            self._solo[(a, b)] = math.inf if t is None else t
        return self._solo[(a, b)]

    def encounter(self, sc: Scenario) -> dict:
        """The scenario's two robots: the summed delay (s), deadlocks and legs abandoned."""
        r = play(self.pair, sc.starts, sc.goals, sc.waits)
        delay, dead = 0.0, 0
        for i in range(2):
            t = r["arrived"][i]
            if t is None:
                dead += 1
                t = HORIZON
            delay += t - sc.waits[i] - self.solo(sc.starts[i], sc.goals[i])
        return {"delay": delay, "deadlocked": dead, "abandoned": sum(r["abandoned"])}


def edge_classes(graph, fidelity: str = "ros") -> dict[tuple[int, int], tuple[float, float]]:
    """Per edge (u < v): the width table's chord width and the planned path's width (m)."""
    from patrol_env.maps.graph import MapError
    from patrol_env.maps.passages import edge_widths
    from patrol_env.maps.plans import edge_plans

    chord = edge_widths(graph)
    try:
        plans = edge_plans(graph)
    except MapError:
        plans = {}
    out = {}
    for u in range(graph.n_vertices):
        for v in graph.neighbors[u]:
            v = int(v)
            if u < v:
                pw = min(
                    plans.get((u, v), {}).get("width", math.inf),
                    plans.get((v, u), {}).get("width", math.inf),
                )
                out[(u, v)] = (chord.get((u, v), math.inf), pw)
    return out


def run_map(
    name: str,
    seeds: int,
    kinds,
    fidelity: str,
    edges=None,
    out=None,
    events_set: dict | None = None,
    backends=("events", "navground"),
) -> list[dict]:
    """Every edge and kind of map ``name`` under the backends (``events_set``: options of the
    event simulator's runs); rows (one per edge, kind, backend and seed) are written to
    ``out`` (a file) as they come."""
    from patrol_env.maps import resolve_map

    graph = resolve_map(name)
    classes = edge_classes(graph, fidelity)
    events_set = dict(events_set or {})
    runners = {
        b: Runner(graph, b, fidelity, **(events_set if b == "events" else {})) for b in backends
    }
    from patrol_env.config import PatrolConfig

    preset = PatrolConfig(fidelity=fidelity)
    lane = 3.0 * preset.costmap_robot_radius + preset.stage_radius  # the single-lane threshold
    rows = []
    for e in edges or sorted(classes):
        chord, planned = classes[e]
        for kind in kinds:
            for seed in range(seeds):
                sc = scenario(graph, e, kind, seed)
                if sc is None:
                    continue
                for b, runner in runners.items():
                    row = {
                        "map": name,
                        "edge": list(e),
                        "length": float(graph.cost[e]),
                        "chord_width": chord,
                        "planned_width": planned,
                        "single_lane": chord < lane,
                        "kind": kind,
                        "seed": seed,
                        "backend": b,
                        "options": events_set if b == "events" else {},
                        "starts": list(sc.starts),
                        "goals": list(sc.goals),
                        **runner.encounter(sc),
                    }
                    rows.append(row)
                    if out is not None:
                        out.write(json.dumps(row) + "\n")
                        out.flush()
    return rows


def _stats(vals: list[float]) -> tuple[float, float, float, float]:
    m = statistics.fmean(vals)
    sd = statistics.stdev(vals) if len(vals) > 1 else 0.0
    return m, sd, min(vals), max(vals)


def summarise(rows: list[dict], events_set: dict | None = None) -> list[dict]:
    """Per map, edge and kind: both backends' delays over the seeds (the event simulator's
    runs with the options ``events_set``) and whether they differ beyond the seeds' spread
    (the ranges do not overlap)."""
    groups: dict[tuple, dict[str, list[dict]]] = {}
    for r in rows:
        if r["backend"] == "events" and r.get("options", {}) != (events_set or {}):
            continue
        key = (r["map"], tuple(r["edge"]), r["kind"])
        groups.setdefault(key, {}).setdefault(r["backend"], []).append(r)
    out = []
    for (m, e, kind), by in sorted(groups.items()):
        if set(by) != {"events", "navground"}:
            continue
        ev, nv = (_stats([r["delay"] for r in by[b]]) for b in ("events", "navground"))
        first = by["events"][0]
        out.append(
            {
                "map": m,
                "edge": e,
                "kind": kind,
                "length": first["length"],
                "chord_width": first["chord_width"],
                "planned_width": first["planned_width"],
                "single_lane": first["single_lane"],
                "seeds": len(by["events"]),
                "events": ev,
                "navground": nv,
                "events_dead": sum(r["deadlocked"] for r in by["events"]),
                "navground_dead": sum(r["deadlocked"] for r in by["navground"]),
                "events_abandoned": sum(r["abandoned"] for r in by["events"]),
                "navground_abandoned": sum(r["abandoned"] for r in by["navground"]),
                "differs": ev[3] < nv[2] or nv[3] < ev[2],
            }
        )
    return out


def _w(x: float) -> str:
    return "inf" if not math.isfinite(x) else f"{x:.2f}"


def table(summary: list[dict], name: str) -> str:
    """The Markdown table of one map (module docstring)."""
    lines = [
        "| edge | length m | width chord / plan m | class | kind | navground delay s | "
        "events delay s | differs | deadlocked nav / ev | abandoned nav / ev |",
        "|" + "---|" * 10,
    ]
    for s in summary:
        if s["map"] != name:
            continue
        nv, ev = s["navground"], s["events"]
        lines.append(
            f"| {s['edge'][0]}-{s['edge'][1]} | {s['length']:.1f} | "
            f"{_w(s['chord_width'])} / {_w(s['planned_width'])} | "
            f"{'single-lane' if s['single_lane'] else 'wide'} | {s['kind'].replace('_', '-')} | "
            f"{nv[0]:.1f} ± {nv[1]:.1f} | {ev[0]:.1f} ± {ev[1]:.1f} | "
            f"{'yes' if s['differs'] else 'no'} | {s['navground_dead']} / {s['events_dead']} | "
            f"{s['navground_abandoned']} / {s['events_abandoned']} |"
        )
    return "\n".join(lines)


#: edge length classes (m) of the head-on excess
LENGTH_CLASSES = (
    (0.0, 3.0, "< 3 m"),
    (3.0, 6.0, "3-6 m"),
    (6.0, 10.0, "6-10 m"),
    (10.0, math.inf, ">= 10 m"),
)


def head_on_fit(summary: list[dict], name: str) -> float:
    """b (s m) of the excess ``b / L`` that fits map ``name``'s head-on edges (navground mean
    minus events mean per edge) by least absolute deviations: the median of ``excess * L``
    weighted by ``1 / L``."""
    pts = sorted(
        ((s["navground"][0] - s["events"][0]) * s["length"], 1.0 / s["length"])
        for s in summary
        if s["map"] == name and s["kind"] == "head_on"
    )
    half, acc = sum(w for _, w in pts) / 2.0, 0.0
    for xl, w in pts:
        acc += w
        if acc >= half:
            return xl
    raise ValueError(f"no head-on edges of {name} in the rows")


def excess_table(summary: list[dict], name: str) -> str:
    """Map ``name``'s head-on edges per length class: edges, medians over the edges of the
    navground delay, the events delay and their difference, and the edges that differ."""
    lines = [
        "| edge length | edges | navground s | events s | excess s | differ |",
        "|---|---|---|---|---|---|",
    ]
    rows = [s for s in summary if s["map"] == name and s["kind"] == "head_on"]
    for lo, hi, label in LENGTH_CLASSES:
        sel = [s for s in rows if lo <= s["length"] < hi]
        if sel:
            nav = statistics.median(s["navground"][0] for s in sel)
            ev = statistics.median(s["events"][0] for s in sel)
            ex = statistics.median(s["navground"][0] - s["events"][0] for s in sel)
            dif = sum(s["differs"] for s in sel)
            lines.append(f"| {label} | {len(sel)} | {nav:.1f} | {ev:.1f} | {ex:+.1f} | {dif} |")
    dif = sum(s["differs"] for s in rows)
    lines.append(f"| all | {len(rows)} | | | | {dif} |")
    return "\n".join(lines)


def _options(text: str) -> dict:
    """``name=value,...`` as options (a value is read as JSON where it parses, else a string)."""
    out = {}
    for item in (t for t in text.split(",") if t):
        name, _, value = item.partition("=")
        try:
            out[name] = json.loads(value)
        except ValueError:
            out[name] = value
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", default="cumberland,broughton")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--fidelity", default="ros")
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--edges", default="", help="u-v,... (default: every edge)")
    ap.add_argument("--json", help="write one row per run to this file (JSON lines)")
    ap.add_argument("--events-set", default="", help="name=value,... for the event simulator")
    ap.add_argument("--backends", default="events,navground")
    ap.add_argument("--table", help="print the tables of the rows in these files (comma list)")
    ap.add_argument(
        "--excess",
        action="store_true",
        help="with --table: the head-on excess per edge length and its fit b / L, per map",
    )
    args = ap.parse_args(argv)
    if args.table:
        rows = []
        for path in args.table.split(","):
            with open(path) as f:
                rows += [json.loads(line) for line in f if line.strip()]
    else:
        kinds = [k for k in args.kinds.split(",") if k]
        edges = [
            tuple(sorted(int(x) for x in e.split("-"))) for e in args.edges.split(",") if e
        ] or None
        rows = []
        out = open(args.json, "a") if args.json else None
        try:
            for name in args.maps.split(","):
                rows += run_map(
                    name,
                    args.seeds,
                    kinds,
                    args.fidelity,
                    edges,
                    out,
                    _options(args.events_set),
                    tuple(b for b in args.backends.split(",") if b),
                )
        finally:
            if out is not None:
                out.close()
    summary = summarise(rows, _options(args.events_set))
    if args.excess:
        for name in dict.fromkeys(r["map"] for r in rows):
            print(f"\n### {name}: head-on excess, fit b / L with b = ", end="")
            print(f"{head_on_fit(summary, name):.2f} s m\n")
            print(excess_table(summary, name))
        return 0
    for name in dict.fromkeys(r["map"] for r in rows):
        print(f"\n### {name}\n")
        print(table(summary, name))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
