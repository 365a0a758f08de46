"""The parallel env's reward (docs/env.md, "Rewards" and "Reward knobs"), from the env config:
its reward layer ``cfg.env.reward`` (``kind``, ``f_weight``, ``consensus_bonus``,
``interval_weight``), the idleness unit ``cfg.env.idleness_scale`` it shares with the
observation, and the episode length ``cfg.world.duration`` (the interval term's scale).

:class:`EpisodeReward` is the one place the reward is computed.  The parallel env calls it at
every step; the batched env steps each episode through the parallel env's ``advance``, and the
decision view (``agents.decision_env``) adds its own shaping terms to the rewards it returns.

* ``kind="idleness"`` (team): minus the time integral over the step of the mean instantaneous
  idleness, divided by ``idleness_scale**2``;
* ``kind="visit"`` (own): the idleness of each vertex the robot visits, divided by
  ``idleness_scale``;
* ``kind="none"``: 0;
* plus the team terms ``f_weight * (F(t) - F(t_prev))`` (pooled F-score change),
  ``consensus_bonus``, paid once when consensus is first reached, and the average-idleness
  term of ``interval_weight = w`` (:class:`IntervalTerm`): each registered visit of v that
  closes a revisit interval changes v's running mean interval, and the term pays
  ``-w * T / (m s^2)`` times the change of the sum over vertices of those means (a vertex
  with no interval counting 0; T = ``duration``, s = ``idleness_scale``), so an episode's
  terms sum to ``-w * T / s^2`` times the average idleness, the scale on which the idleness
  reward sums to ``-T / s^2`` times the time-averaged idleness.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from patrol_env.config_layers import EnvConfig
    from patrol_env.sim.core import PatrolSim


class IntervalTerm:
    """The running per-vertex revisit intervals of one episode, replayed from the simulator's
    visit log, and the change of the sum over vertices of their means (module docstring)."""

    __slots__ = ("_last", "_seen", "_sum", "_cnt", "_visits")

    def start(self, sim: PatrolSim) -> None:
        """A new episode of ``sim`` has begun: its start vertices are the first visits."""
        self._last = [float(x) for x in sim.last_visit]
        self._seen = [bool(c) for c in sim.visit_count]
        self._sum = [0.0] * len(self._last)
        self._cnt = [0] * len(self._last)
        self._visits = sim.n_visits

    def step(self, sim: PatrolSim) -> float:
        """Change of the sum over vertices of the mean revisit interval (0 for a vertex with no
        interval) over the visits registered since the previous call."""
        k = sim.n_visits - self._visits
        self._visits = sim.n_visits
        if k <= 0:
            return 0.0
        log = sim.visit_log
        if k > len(log):
            raise RuntimeError(
                f"reward_interval_weight: {k} visits in one step but the visit log keeps {len(log)}"
            )
        last, seen, isum, icnt = self._last, self._seen, self._sum, self._cnt
        change = 0.0
        for t, _, v in log[len(log) - k :]:
            if seen[v]:
                c = icnt[v]
                total = isum[v] + (t - last[v])
                change += total / (c + 1) - (isum[v] / c if c else 0.0)
                isum[v] = total
                icnt[v] = c + 1
            else:
                seen[v] = True
            last[v] = t
        return change


class EpisodeReward:
    """The reward of one env's episodes: its parameters read once from ``env`` (an
    :class:`~patrol_env.config_layers.EnvConfig`) and the episode length ``duration`` (s),
    its per-episode state set by :meth:`start`."""

    __slots__ = (
        "kind",
        "f_weight",
        "consensus_bonus",
        "interval_weight",
        "idleness_scale",
        "duration",
        "n",
        "m",
        "_f_prev",
        "_paid_consensus",
        "_visit_prev",
        "_intervals",
        "_interval_coef",
    )

    def __init__(self, env: EnvConfig, n_robots: int, n_vertices: int, duration: float) -> None:
        reward = env.reward
        self.kind = reward.kind
        self.f_weight = reward.f_weight
        self.consensus_bonus = reward.consensus_bonus
        self.idleness_scale = env.idleness_scale
        self.duration = float(duration)
        self.n, self.m = n_robots, n_vertices
        #: the interval sums are kept only when the term is on at construction
        self._intervals = IntervalTerm() if reward.interval_weight > 0 else None
        self.set_interval_weight(reward.interval_weight)

    def set_interval_weight(self, weight: float) -> None:
        """Pay the average-idleness term with weight ``weight`` (finite, >= 0) from the next
        step on: a learner's schedule of it (the decision view's dual ascent,
        ``agents.train`` ``interval_target``); the config keeps the weight it started with.
        Only for a reward built with ``interval_weight > 0``, which keeps the interval sums."""
        if not (isinstance(weight, (int, float)) and np.isfinite(weight) and weight >= 0):
            raise ValueError(f"reward_interval_weight={weight!r}: must be a finite number >= 0")
        if self._intervals is None and weight:
            raise ValueError(
                "set_interval_weight: build the env with reward_interval_weight > 0 "
                "(the interval sums are kept only then)"
            )
        self.interval_weight = float(weight)
        scale = self.interval_weight / (self.m * self.idleness_scale**2)
        self._interval_coef = -scale * self.duration

    def start(self, sim: PatrolSim) -> None:
        """A new episode of ``sim`` has begun (after its reset)."""
        self._f_prev = sim.tracker.f_score
        self._paid_consensus = sim.tracker.consensus_time is not None
        self._visit_prev = np.asarray(sim.visit_reward)
        if self._intervals is not None:
            self._intervals.start(sim)

    def step(self, sim: PatrolSim, i_prev: float) -> np.ndarray:
        """Every robot's reward (n,) for the step that just ended, ``i_prev`` the idleness
        integral of ``sim`` at its start."""
        team = 0.0
        if self.kind == "idleness":
            team -= (sim.idleness_integral() - i_prev) / (self.m * self.idleness_scale**2)
        if self.f_weight:
            f = sim.tracker.f_score
            team += self.f_weight * (f - self._f_prev)
            self._f_prev = f
        if (
            self.consensus_bonus
            and not self._paid_consensus
            and sim.tracker.consensus_time is not None
        ):
            team += self.consensus_bonus
            self._paid_consensus = True
        rew = np.empty(self.n)  # np.full's Python wrapper costs more than this
        rew.fill(team)
        if self.kind == "visit":
            vr = np.asarray(sim.visit_reward)
            rew += (vr - self._visit_prev) / self.idleness_scale
            self._visit_prev = vr
        if self._intervals is not None:
            change = self._intervals.step(sim)  # the sums follow the visits at any weight
            if self.interval_weight:
                rew += self._interval_coef * change
        return rew
