"""Dynamic anomalies: a schedule of ground-truth changes drawn at reset (docs/perception.md, Dynamic anomalies).

The schedule is a list of changes ``(time, vertex, on)`` (``on`` = 1: the anomaly appears at
``vertex``, 0: it disappears), sorted by time; equal times keep their list order (a move is its
"off" then its "on").  The simulator pushes one ``TRUTH`` event per change
(:mod:`patrol_env.sim.core`), so changes happen at exact times between the other events.  Two
sources, from the config (mutually exclusive, checked there):

``anomaly_schedule``
    explicit changes, used as given (times > 0; the initial anomalies are ``anomalies``).
``anomaly_appear_rate``, ``anomaly_vanish_rate``, ``anomaly_move_rate`` (per hour)
    a continuous-time Markov process started at t = 0 from the initial anomalies, simulated
    exactly (Gillespie) with the episode generator up to ``duration``.  With A the set of
    anomalous vertices and m the number of vertices, the next event comes after an exponential
    time of total rate ``R = a [|A| < m] + (v + k) |A|`` (a, v, k the three rates in 1/s):

    * appear (rate a): a uniformly random vertex not in A becomes anomalous;
    * vanish (rate v per anomaly): a uniformly random anomaly disappears;
    * move (rate k per anomaly): a uniformly random anomaly moves to a uniformly random
      neighbour not in A (two changes at the same time: off, then on); with no such neighbour
      nothing changes.

    Draw order per event: the waiting time (``rng.exponential``), the event type
    (``rng.random``), then the vertices (``rng.integers`` over sorted candidate lists).

Nothing is drawn when every rate is 0 and no schedule is given, so static and intermittent
anomalies keep their random streams (and trajectories) unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from patrol_env.sim.events import TRUTH

Change = tuple[float, int, int]


def is_dynamic(cfg: Any) -> bool:
    """Whether the config asks for dynamic anomalies (a schedule or a positive rate)."""
    return bool(cfg.anomalies.schedule) or any(
        r > 0
        for r in (cfg.anomalies.appear_rate, cfg.anomalies.vanish_rate, cfg.anomalies.move_rate)
    )


def build_schedule(
    cfg: Any, neighbors: Sequence[Sequence[int]], initial: Sequence[int], rng: np.random.Generator
) -> list[Change]:
    """The episode's changes after t = 0 (see the module docstring); [] for static anomalies."""
    if cfg.anomalies.schedule:
        order = sorted(
            range(len(cfg.anomalies.schedule)), key=lambda k: cfg.anomalies.schedule[k][0]
        )
        return [tuple(cfg.anomalies.schedule[k]) for k in order]
    if not is_dynamic(cfg):
        return []
    m = len(neighbors)
    a, v, k = (
        r / 3600.0
        for r in (cfg.anomalies.appear_rate, cfg.anomalies.vanish_rate, cfg.anomalies.move_rate)
    )
    active = set(int(x) for x in initial)
    out: list[Change] = []
    t = 0.0
    while True:
        ra = a if len(active) < m else 0.0
        rv, rk = v * len(active), k * len(active)
        total = ra + rv + rk
        if total <= 0.0:
            return out
        t += float(rng.exponential(1.0 / total))
        if t >= cfg.duration:
            return out
        u = float(rng.random()) * total
        if u < ra:
            free = [x for x in range(m) if x not in active]
            x = free[int(rng.integers(len(free)))]
            active.add(x)
            out.append((t, x, 1))
            continue
        cur = sorted(active)
        x = cur[int(rng.integers(len(cur)))]
        if u < ra + rv:
            active.discard(x)
            out.append((t, x, 0))
            continue
        dest = [int(w) for w in sorted(neighbors[x]) if int(w) not in active]
        if not dest:
            continue
        w = dest[int(rng.integers(len(dest)))]
        active.discard(x)
        active.add(w)
        out += [(t, x, 0), (t, w, 1)]


def truth_at(initial: Sequence[int], changes: Sequence[Change], m: int, t: float) -> np.ndarray:
    """The 0/1 ground truth at time t (changes at exactly t applied) from the initial anomalies
    and a change list: the reference the tests check the simulator against."""
    s = np.zeros(m, dtype=np.int8)
    s[list(initial)] = 1
    for tc, x, on in changes:
        if tc > t:
            break
        s[x] = on
    return s


class GroundTruth:
    """The ground truth over an episode (PatrolSim's ``ground``): it pushes the ``TRUTH``
    events at reset (the appearance ``anomaly_appear_time``, the intermittent switches
    ``anomaly_on_time`` / ``anomaly_off_time``, the dynamic schedule) and handles them."""

    def __init__(self, config, neighbors) -> None:
        self.cfg, self.neighbors = config, neighbors

    def handles(self) -> dict:
        return {TRUTH: self.on_truth}

    def listens(self) -> dict:
        return {}

    def start(self, rng: np.random.Generator, events, world) -> None:
        """A new episode: the truth at t = 0 and its changes (``world.schedule`` drawn here)."""
        cfg = self.cfg
        self.ev, self.world = events, world
        if cfg.anomalies.appear_time <= 0.0:
            world.truth[:] = world.truth_target
            self._schedule_switch(0.0, on=True)
        elif cfg.anomalies.appear_time < cfg.duration:
            events.push(cfg.anomalies.appear_time, TRUTH, 1, 0, 0)
        # dynamic anomalies: one TRUTH event (a = 2, b = index) per change
        world.schedule = build_schedule(cfg, self.neighbors, world.anomalies, rng)
        for k, change in enumerate(world.schedule):
            events.push(change[0], TRUTH, 2, k, 0)

    def on_truth(self, a: int, b: int, t: float, ver: int) -> None:
        """TRUTH: a = 1 switches the anomalies on, 0 off, 2 applies change b of the schedule."""
        world = self.world
        if a == 2:
            _, v, on = world.schedule[b]
            world.truth[v] = on
        else:
            world.truth[:] = world.truth_target if a else 0
        world.tracker.retruth(world.truth, t)
        world.tracker.consensus_time = None
        world.tracker._after(t)
        world.detection.truth(t, world.truth)
        if a != 2:
            self._schedule_switch(t, on=bool(a))

    def _schedule_switch(self, t: float, on: bool) -> None:
        """Intermittent anomalies: the next on/off switch after the one at time t."""
        cfg = self.cfg
        if cfg.anomalies.on_time <= 0.0:
            return
        nxt = t + (cfg.anomalies.on_time if on else cfg.anomalies.off_time)
        if nxt < cfg.duration:
            self.ev.push(nxt, TRUTH, 0 if on else 1, 0, 0)


__all__ = ["Change", "GroundTruth", "build_schedule", "is_dynamic", "truth_at"]
