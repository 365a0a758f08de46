"""The parallel env's reward (docs/env.md, "Rewards" and "Reward knobs"), from the env config
alone: its reward layer ``cfg.env.reward`` (``kind``, ``f_weight``, ``consensus_bonus``) and
the idleness unit ``cfg.env.idleness_scale`` it shares with the observation.

:class:`EpisodeReward` is the one place the reward is computed.  The parallel env calls it at
every step; the batched env steps each episode through the parallel env's ``advance``, and the
decision view (``agents.decision_env``) adds its own shaping terms to the rewards it returns.

* ``kind="idleness"`` (team): minus the time integral over the step of the mean instantaneous
  idleness, divided by ``idleness_scale**2``;
* ``kind="visit"`` (own): the idleness of each vertex the robot visits, divided by
  ``idleness_scale``;
* ``kind="none"``: 0;
* plus the team terms ``f_weight * (F(t) - F(t_prev))`` (pooled F-score change) and
  ``consensus_bonus``, paid once when consensus is first reached.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from patrol_env.config_layers import EnvConfig
    from patrol_env.sim.core import PatrolSim


class EpisodeReward:
    """The reward of one env's episodes: its parameters read once from ``env`` (an
    :class:`~patrol_env.config_layers.EnvConfig`), its per-episode state set by :meth:`start`."""

    __slots__ = (
        "kind",
        "f_weight",
        "consensus_bonus",
        "idleness_scale",
        "n",
        "m",
        "_f_prev",
        "_paid_consensus",
        "_visit_prev",
    )

    def __init__(self, env: EnvConfig, n_robots: int, n_vertices: int) -> None:
        reward = env.reward
        self.kind = reward.kind
        self.f_weight = reward.f_weight
        self.consensus_bonus = reward.consensus_bonus
        self.idleness_scale = env.idleness_scale
        self.n, self.m = n_robots, n_vertices

    def start(self, sim: PatrolSim) -> None:
        """A new episode of ``sim`` has begun (after its reset)."""
        self._f_prev = sim.tracker.f_score
        self._paid_consensus = sim.tracker.consensus_time is not None
        self._visit_prev = np.asarray(sim.visit_reward)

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
        return rew
