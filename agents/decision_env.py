"""The single-agent decision view of the patrol team, for shared-parameter learning.

=====================  ============================================================
Import                 ``gymnasium.make("patrol_env/PatrolDecision-v0", map="office")``
                       or ``agents.PatrolDecisionEnv(map, **options)``
Actions                Discrete(m): the goal vertex of the robot being served
Action masks           ``env.action_masks()`` (bool, (m,)): that robot's valid goals
Observation            Box((5m+1,) float32), or (5m+1+n,) with ``robot_id=True``
Episode end            Truncation when the parallel env truncates (``duration``)
=====================  ============================================================

Description
-----------
Wraps one :func:`patrol_env.make` parallel env.  One ``step`` is ONE robot's decision.  The
robots that must decide at the current simulated instant (``infos[a]["decision"]``) are served
one after another in id order; their actions are collected and the parallel env's ``step`` is
called once the last of them has chosen, which advances simulated time to the next instant
where some robot decides.  So decisions are served exactly once each, in event order, and SB3's
``make_vec_env`` / ``SubprocVecEnv`` and sb3-contrib ``MaskablePPO`` work unchanged.  Under
robot failures (``failures``, ``failure_rate``; docs/model.md, "Robot failures") a failed robot
is never served (the simulator never lists it as deciding) and reads like an absent robot in
the others' observations; the episode goes on with the robots that remain, and when none
remains it runs to ``duration`` within the step that served the last decision.

Observation Space
-----------------
The observation returned by ``reset`` and ``step`` is that of the NEXT robot to decide: the
parallel env's ``obs[robot]["observation"]`` (fields documented in :mod:`patrol_env.env`:
own vertex and goal one-hots, shared idleness / ``idleness_scale``, own belief codes, number of
other robots heading for each vertex, time / ``duration``), with one change: the intention
counts ``[4m, 5m)`` include the goals chosen earlier at the same instant by robots served
before it (the broadcast is instantaneous, as for the scripted policies' ``intentions()``).
``robot_id=True`` appends a one-hot of the robot's id (n entries).  After the last step of an
episode (truncation) the observation is the final one of the lowest-id pending robot, else of
robot 0.

Rewards and attribution
-----------------------
Rewards come from the parallel env (``reward``, ``reward_f_weight``, ``reward_consensus_bonus``
and ``idleness_scale`` of :class:`patrol_env.PatrolConfig`).  Parallel step k covers simulated
time (t_{k-1}, t_k] and gives robot i the reward r_{k,i} (the same team reward for every robot
except with ``reward="visit"``).  With ``gamma_t = time_gamma`` (per simulated second, default
1: no discount):

``attribution="robot"`` (default)
    each robot i keeps an accumulator A_i = sum over parallel steps k since its previous
    decision (at time tau_i) of r_{k,i} * gamma_t ** (t_k - tau_i).  The step that serves robot
    i's decision returns A_i and resets it (tau_i := now): the reward returned for a decision is
    the team reward accumulated since that robot's previous decision (0 for its first decision).
    At the end of the episode the final step's reward also includes every robot's leftover
    A_j (rewards accumulated after its last decision).  With gamma_t = 1 the episode's rewards
    sum to sum_k sum_i r_{k,i} (n times the team return).
``attribution="event"``
    the step that triggers parallel step k returns sum_i r_{k,i} * gamma_t ** (t_k - t_{k-1})
    (the reward that follows the decisions just taken); the other steps (robots served earlier
    at the same instant) return 0.  Same undiscounted episode total as ``"robot"``.

``average_reward=True`` (default False) makes the rewards differential, as in average-reward
semi-MDPs: before attribution, r_{k,i} becomes r_{k,i} - rho * (t_k - t_{k-1}), where rho is
the mean reward per robot per simulated second of this env's previous episodes (an exponential
average with weight 1/2; rho = 0 during the first episode).  Without it a per-decision discount
makes decisions that come sooner cost less (docs/agents.md, Choosing the reward and the discount); with it a step's expected
reward no longer scales with its duration.  ``reward_rate`` reads rho.

``reward_interval_weight=w`` (default 0; dimensionless) is the env's average-idleness reward
term (the ``PatrolConfig`` option ``reward_interval_weight``, computed in
:mod:`patrol_env.reward`): the view passes it to its parallel envs (giving it both ways with
two values is an error), so the term is in the parallel env's rewards, before the reward rate
and the attribution.  Its episode sum is exactly ``-w * T / s^2`` times the code's average
idleness (T = ``duration``, s = ``idleness_scale``; ``summarize_intervals``: the mean over
vertices of each vertex's mean revisit interval, a vertex with no interval yet counting 0
instead of being left out), the same scale as the plain term, whose episode sum is ``-T /
s^2`` times the time-averaged idleness.  Each visit of v that closes an interval ``iv``
changes v's running mean interval ``g_v = S_v / c_v`` (S_v the sum of its c_v intervals) by
``(iv - g_v) / (c_v + 1)`` (by ``iv`` for its first interval), and the term pays ``-w * T /
(m s^2)`` times that change: a visit that comes before v's mean interval has elapsed earns, a
late one costs, and the changes telescope to the final per-vertex means.  The return is then
``-(T / s^2) * (TAI + w * AI)`` up to a constant, so a 1 % change of AI weighs as much as a 1 %
change of TAI when ``w = TAI / AI`` (docs/agents.md, "Choosing the reward and the discount").
Exact for the visits the simulator registers.  The term depends on each vertex's interval
count and mean, which the plain observations do not show; ``obs_visit_stats=True`` (graph
mode) adds them.  :meth:`PatrolDecisionEnv.set_interval_weight` changes the weight between
steps (a training loop's dual ascent).

Experimental reward terms
-------------------------
``experimental=ExperimentalReward(...)`` (:class:`ExperimentalReward`; default: none of them)
holds the research terms that no shipped model uses, documented with what was measured in
docs/agents.md ("Experimental reward terms").  They are added at the same place as
``reward_interval_weight``:

``sq_weight=w`` (default 0): minus ``w`` times the time integral over the step of the mean over
vertices of the *squared* instantaneous idleness, in units of ``idleness_scale``
(``-w / (m s^3) * integral of sum_v (t - last_visit_v)^2 dt``).  It weighs a vertex's neglect by
its length, so long gaps cost more than under the plain idleness integral.  Computed from the
last-visit times before and after the step: exact when every vertex is visited at most once
inside a step (in the neighbour action mode a visit is an arrival, which ends the step).

``visit_bonus=b`` (default 0; b in s^2): ``+ b / (m s^2)`` per visit the simulator registers in
the step (``sim.n_visits``), i.e. each visit is credited as ``b`` s^2 of one vertex's idleness
integral, the unit of the plain ``reward="idleness"`` term.  Near a regime with time-averaged
idleness ``TAI`` and average idleness ``AI`` where every vertex is visited about equally often,
one more visit lowers ``AI`` by about ``AI^2 / (m T)``, so with ``b = TAI * AI`` a 1 % drop of
the average idleness earns as much as a 1 % drop of the time-averaged idleness.  The bonus is
the same for every visit, while the metric's gain from a visit to v grows with v's mean
interval squared.

``interval_form`` (default ``"exact"``: as above, the env's term) changes how
``reward_interval_weight`` is paid: the two other forms are the view's own terms (the env
option must then stay 0).  ``"continuous"`` pays the same target as a cost per second: minus ``w / (m s^2)`` times the time
integral over the step of ``sum_v h_v(t)``, with ``h_v(t) = (S_v + t - last_v) / (c_v + 1)`` the
mean revisit interval v would have if it were visited now (its idleness for a vertex with no
interval yet).  A vertex revisited steadily every g s has ``h_v`` about g, so the episode sum is
about ``-w * T / s^2`` times the average idleness (``h_v`` rises between visits and drops at
each).  Computed exactly, piecewise between the visits of the step.  ``"linear"`` pays the
first-order change of the target, evenly over the episode: each visit that closes an interval of
v pays ``+ w / (m s^2) * g_v^2``, with ``g_v`` a reference mean interval frozen within an
episode: the per-vertex ``t / max(c_v, 1)`` at the end of the previous episodes of the same map
entry (an average with weight 1/2, like the reward rate; ``interval_reference()`` reads it);
during the first episode, ``t / c_v`` at the visit.  (Using the policy's *current* mean interval
would reward longer intervals: a steady revisit every g s would collect ``(T / g) g^2``.)  At a
fixed point the bonuses are the gradient of ``w`` times the average idleness in the visit
counts, so a policy maximising the return is a stationary point of ``TAI + w * AI``.

``interval_target`` / ``interval_step`` are read by :func:`agents.train.train` only (dual ascent
on ``reward_interval_weight``, see :class:`agents.train.TrainConfig`); the view ignores them.

Episode End
-----------
* Termination: never.
* Truncation: when the parallel env truncates (simulated time reaches ``duration``).

``info``: ``robot`` (id of the robot whose observation is returned), ``time`` (simulated s),
``action_mask`` (that robot's valid goals, bool; a copy of ``action_masks()``),
``invalid_actions`` (actions outside the mask so far in the episode: each was replaced by the
lowest valid one, the parallel env's default ``invalid_action="keep"``; ``"raise"`` makes them
a ``ValueError`` instead); at truncation also ``episode_metrics`` (the scalar entries of
``env.summary()``).

Graph observations and several maps
-----------------------------------
With ``obs_mode="graph"`` the observation is the parallel env's graph dict
(:mod:`patrol_env.graph_obs`), the intention column of its ``nodes`` patched as above, and the
action space is ``Discrete(max_vertices)``.  ``maps=[...]`` (entries: a map, or ``(map,
n_robots)``) or ``maps=callable(rng) -> map or (map, n_robots)`` makes every reset draw the
episode's map and team size from the view's generator (one cached parallel env per entry), so
one policy trains across maps and team sizes; all of them must give the same observation space
(graph mode with one ``max_vertices``: pass it as an option).  With ``average_reward`` each
map entry keeps its own reward rate rho (the rates of different maps and team sizes differ).

Episode variants
----------------
``variants=[{field: value, ...}, ...]`` (PatrolConfig fields, e.g. ``{"message_loss": 0.5,
"exchange_loss": 0.5}``) makes every reset draw one of them, uniformly, from the view's
generator (after the map draw of ``maps``); the episode runs with those fields on top of the
options (one cached parallel env per map entry and variant, each with its own reward rate).
A reset without a seed then draws the episode's seed from the view's generator too, as with
``maps``.  All variants must give the same observation and action spaces.  Without
``variants`` nothing is drawn.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from patrol_env.encode import flat_layout
from patrol_env.env import PatrolEnv, make
from patrol_env.graph_obs import patch_graph_intentions
from patrol_env.sim.knowledge import intentions_at_once

INTERVAL_FORMS = ("exact", "continuous", "linear")
ATTRIBUTIONS = ("robot", "event")


def _number(name: str, value: Any, minimum: float = 0.0) -> float:
    """``value`` as a finite float >= ``minimum`` (ValueError naming ``name`` otherwise)."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or value < minimum
    ):
        raise ValueError(f"{name}={value!r}: must be a finite number >= {minimum:g}")
    return float(value)


@dataclass(frozen=True)
class ExperimentalReward:
    """Research reward terms of the decision view that no shipped model uses (module doc,
    "Experimental reward terms"; docs/agents.md records what they gave).  Experimental: they
    may change or go.  Passed as ``PatrolDecisionEnv(experimental=...)`` and
    ``TrainConfig(experimental=...)``; the defaults add nothing.

    Args:
        sq_weight: weight of the squared-idleness team term (>= 0).
        visit_bonus: per-visit team term, in s^2 of idleness integral (>= 0).
        interval_form: how ``reward_interval_weight`` is paid: ``"exact"`` (per visit, the
            change of the vertex's mean interval), ``"continuous"`` (per second) or
            ``"linear"`` (per revisit, a frozen reference).
        interval_target: train only: hold the training episodes' average idleness at or below
            this many seconds by dual ascent on ``reward_interval_weight`` (None: off).
        interval_step: train only: the dual step (> 0).
    """

    sq_weight: float = 0.0
    visit_bonus: float = 0.0
    interval_form: str = "exact"
    interval_target: float | None = None
    interval_step: float = 1.0

    #: the decision-view keyword of each field before it moved here (saved configs use them)
    LEGACY = {
        "reward_sq_weight": "sq_weight",
        "reward_visit_bonus": "visit_bonus",
        "reward_interval_form": "interval_form",
    }

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "sq_weight", _number("ExperimentalReward.sq_weight", self.sq_weight)
        )
        object.__setattr__(
            self, "visit_bonus", _number("ExperimentalReward.visit_bonus", self.visit_bonus)
        )
        if self.interval_form not in INTERVAL_FORMS:
            raise ValueError(
                f"ExperimentalReward.interval_form={self.interval_form!r}: must be "
                f"one of {INTERVAL_FORMS}"
            )
        if self.interval_target is not None:
            t = _number("ExperimentalReward.interval_target", self.interval_target)
            if t <= 0:
                raise ValueError(
                    f"ExperimentalReward.interval_target={t!r}: must be > 0 s (or None)"
                )
            object.__setattr__(self, "interval_target", t)
        step = _number("ExperimentalReward.interval_step", self.interval_step)
        if step <= 0:
            raise ValueError(f"ExperimentalReward.interval_step={step!r}: must be > 0")
        object.__setattr__(self, "interval_step", step)

    def to_dict(self) -> dict[str, Any]:
        """The fields that differ from their defaults (``{}``: no experimental term)."""
        default = ExperimentalReward()
        return {k: v for k, v in asdict(self).items() if v != getattr(default, k)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> ExperimentalReward:
        """From :meth:`to_dict` (``None``: the defaults); unknown keys raise with a hint."""
        if isinstance(data, ExperimentalReward):
            return data
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ValueError(
                f"experimental={data!r}: must be an ExperimentalReward or a mapping of its fields"
            )
        known = [f.name for f in fields(cls)]
        for k in data:
            if k not in known:
                near = difflib.get_close_matches(str(k), known + list(cls.LEGACY), n=1)
                hint = f"; did you mean {near[0]!r}?" if near else ""
                raise ValueError(
                    f"ExperimentalReward: unknown field {k!r} (known: {', '.join(known)}){hint}"
                )
        return cls(**data)

    @classmethod
    def split_legacy(cls, view: Mapping[str, Any]) -> tuple[dict[str, Any], ExperimentalReward]:
        """A saved decision-view options dict as (main options, experimental terms): the
        options saved before the experimental terms moved here (``reward_sq_weight``,
        ``reward_visit_bonus``, ``reward_interval_form``) and an ``experimental`` entry are
        merged into one :class:`ExperimentalReward`."""
        main = dict(view)
        exp = dict(cls.from_dict(main.pop("experimental", None)).to_dict())
        for old, new in cls.LEGACY.items():
            if old in main:
                exp[new] = main.pop(old)
        return main, cls.from_dict(exp)


def patch_intentions(vec: np.ndarray, m: int, moves: list[tuple[int, int, int]], own: int) -> None:
    """Update the intention counts (the ``intentions`` slice of the m-vertex flat layout,
    :class:`patrol_env.encode.FlatLayout`) in place with goals chosen at this instant.

    ``moves`` lists ``(robot, old_goal, new_goal)`` of robots served earlier at the same instant;
    the robot ``own`` does not count itself.
    """
    flat_layout(m).patch_intentions(vec, moves, own)


def squared_idleness_integral(lv0: np.ndarray, lv1: np.ndarray, t0: float, t1: float) -> float:
    """Integral over [t0, t1] of sum_v (t - last_visit_v)^2, given the last-visit times
    ``lv0`` at t0 and ``lv1`` at t1 (at most one visit per vertex inside the interval; a vertex
    visited at time u in (t0, t1] has lv1 = u)."""
    a = t0 - lv0
    u = np.minimum(np.maximum(lv1, t0), t1)  # the visit time, or t1 for an unvisited vertex
    u = np.where(lv1 > lv0, u, t1)
    before = ((u - lv0) ** 3 - a**3) / 3.0
    after = (t1 - u) ** 3 / 3.0
    return float(before.sum() + after.sum())


def scalar_metrics(summary: dict[str, Any]) -> dict[str, Any]:
    """The scalar (number or None) entries of an env summary."""
    return {
        k: v
        for k, v in summary.items()
        if v is None or isinstance(v, (int, float, np.integer, np.floating))
    }


def _variants(variants: Any) -> tuple[dict[str, Any], ...] | None:
    """``variants`` as a tuple of dicts of PatrolConfig fields (None: no variants)."""
    if variants is None:
        return None
    if isinstance(variants, (str, Mapping)) or not hasattr(variants, "__iter__"):
        raise ValueError(f"variants={variants!r}: must be a list of dicts of PatrolConfig fields")
    out = tuple(variants)
    if not out or not all(isinstance(v, Mapping) for v in out):
        raise ValueError(
            f"variants={variants!r}: must be a non-empty list of dicts of PatrolConfig fields"
        )
    return tuple(dict(v) for v in out)


class PatrolDecisionEnv(gym.Env):
    """Single-agent Gymnasium view: one step = one robot's decision (see the module docstring).

    Args:
        map: built-in map name, ``.graph`` path or graph object (as :func:`patrol_env.make`).
        attribution: ``"robot"`` or ``"event"`` (see Rewards and attribution).
        time_gamma: discount per simulated second applied inside a returned reward (0 < g <= 1).
        average_reward: subtract the running reward rate times the step duration.
        reward_interval_weight: weight of the average-idleness team term, passed to the
            env's ``reward_interval_weight`` (see Rewards).
        experimental: an :class:`ExperimentalReward` (or a mapping of its fields): research
            terms no shipped model uses (see Experimental reward terms).
        robot_id: append a one-hot of the robot id to the observation.
        render_mode: passed to the parallel env.
        config: a base :class:`patrol_env.PatrolConfig`; ``options`` override its fields.
        maps: train across maps (see Graph observations and several maps).
        variants: PatrolConfig overrides, one drawn per episode (see Episode variants).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 4}

    def __init__(
        self,
        map: Any = "office",
        *,
        attribution: str = "robot",
        time_gamma: float = 1.0,
        robot_id: bool = False,
        average_reward: bool = False,
        reward_interval_weight: float = 0.0,
        experimental: ExperimentalReward | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        config: Any = None,
        maps: Any = None,
        variants: Any = None,
        **options: Any,
    ) -> None:
        if attribution not in ATTRIBUTIONS:
            raise ValueError(f"attribution={attribution!r}: must be one of {ATTRIBUTIONS}")
        if not (isinstance(time_gamma, (int, float)) and 0.0 < time_gamma <= 1.0):
            raise ValueError(f"time_gamma={time_gamma!r}: must be a number in (0, 1]")
        reward_interval_weight = _number("reward_interval_weight", reward_interval_weight)
        for old, new in ExperimentalReward.LEGACY.items():
            if old in options:
                raise TypeError(
                    f"PatrolDecisionEnv: {old} is an experimental reward term: pass "
                    f"experimental=ExperimentalReward({new}=...) (saved view "
                    f"options: ExperimentalReward.split_legacy)"
                )
        exp = ExperimentalReward.from_dict(experimental)
        in_env = options.get("reward_interval_weight")
        if in_env is None and config is not None:
            in_env = config.env.reward.interval_weight
        #: the exact form is the env's own reward term (patrol_env/reward.py): passed through
        self._env_interval = exp.interval_form == "exact"
        if self._env_interval and reward_interval_weight:
            if in_env and in_env != reward_interval_weight:
                raise ValueError(
                    f"reward_interval_weight={reward_interval_weight!r} and the env option "
                    f"reward_interval_weight={in_env!r}: give it once"
                )
            options["reward_interval_weight"] = reward_interval_weight
        elif not self._env_interval and in_env:
            raise ValueError(
                f"the env option reward_interval_weight={in_env!r} pays the exact form; "
                f"interval_form={exp.interval_form!r} pays the view's own: pass the weight as "
                f"PatrolDecisionEnv(reward_interval_weight=...) only"
            )
        if config is not None:
            options["config"] = config
        self._options = dict(options)
        self._render = render_mode
        self._maps = maps
        self._variants = _variants(variants)
        self._envs: dict[Any, PatrolEnv] = {}
        if maps is not None and not callable(maps):
            if len(maps) == 0:
                raise ValueError("maps: give at least one map")
            map = maps[0]
        self._map = map
        if self._variants is not None:  # every variant must build, with the same spaces
            for k in range(len(self._variants)):
                self._env_for(map, k)
        self.par: PatrolEnv = self._env_for(map, 0 if self._variants is not None else None)
        self.config = self.par.config
        self.render_mode = render_mode
        self.attribution = attribution
        self.time_gamma = float(time_gamma)
        self.average_reward = bool(average_reward)
        self.experimental = exp
        self._sq_weight = exp.sq_weight
        self._visit_bonus = exp.visit_bonus
        self._interval_form = exp.interval_form
        if self._env_interval:
            self.reward_interval_weight = self.par.config.env.reward.interval_weight
        else:
            self.reward_interval_weight = reward_interval_weight
        #: the view's own interval sums: the experimental forms only
        self._track_intervals = not self._env_interval and self.reward_interval_weight > 0
        self._reference: dict[int, np.ndarray] = {}  # linear form: per parallel env
        self.reward_rate = 0.0
        self._episodes = 0
        self._rates: dict[int, tuple[float, int]] = {}  # per parallel env: (rho, episodes)
        self._ep_reward = 0.0
        self.robot_id = bool(robot_id)
        self.graph_mode = self.config.env.observation.mode == "graph"
        if self.graph_mode and self.robot_id:
            raise ValueError(
                "robot_id=True is for the flat observation; the graph observation "
                "already holds the robot's index"
            )
        self._bind(self.par)
        space = self.par.observation_space(self._agents[0])["observation"]
        if self.graph_mode:
            self.observation_space = space
        else:
            low, high = space.low, space.high
            if self.robot_id:
                low = np.concatenate([low, np.zeros(self.n, np.float32)])
                high = np.concatenate([high, np.ones(self.n, np.float32)])
            self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = self.par.action_space(self._agents[0])
        self._done = True

    def _env_for(self, entry: Any, variant: int | None = None) -> PatrolEnv:
        """The (cached) parallel env of a map entry (a map, or (map, n_robots)) and variant
        (an index into ``variants``, or None)."""
        if isinstance(entry, list):
            entry = tuple(entry)
        key = entry if isinstance(entry, (str, tuple)) else id(entry)
        if variant is not None:
            key = (key, "variant", variant)
        env = self._envs.get(key)
        if env is None:
            opts = dict(self._options)
            if variant is not None:
                opts.update(self._variants[variant])
            the_map = entry
            if isinstance(entry, tuple):
                the_map, opts["n_robots"] = entry
            env = make(the_map, render_mode=self._render, **opts)
            weight = getattr(self, "reward_interval_weight", None)
            if self._env_interval and weight is not None:  # after set_interval_weight
                env.episode_reward.set_interval_weight(weight)
            if self._envs:
                first = next(iter(self._envs.values()))
                a, b = first.possible_agents[0], env.possible_agents[0]
                if env.observation_space(b) != first.observation_space(a) or env.action_space(
                    b
                ) != first.action_space(a):
                    what = "" if variant is None else f" with variant {self._variants[variant]}"
                    raise ValueError(
                        f"maps/variants: {entry!r}{what} gives other observation/action "
                        f"spaces than the first env (use obs_mode='graph' with one "
                        f"max_vertices for maps of different sizes)"
                    )
            self._envs[key] = env
        return env

    def _bind(self, par: PatrolEnv) -> None:
        """Serve ``par`` from now on (its team size and map; each has its own reward rate)."""
        if getattr(self, "par", None) is not None and hasattr(self, "_rates"):
            self._rates[id(self.par)] = (self.reward_rate, self._episodes)
            self.reward_rate, self._episodes = self._rates.get(id(par), (0.0, 0))
        self.par = par
        self.config = par.config
        self.n = par.config.world.n_robots
        self.m = par.n_vertices
        self._agents = list(par.possible_agents)
        self._raise = par.config.env.action.invalid == "raise"
        self._eye = np.eye(self.n, dtype=np.float32)
        self._acc = np.zeros(self.n)
        self._tau = np.zeros(self.n)
        self.decision_counts = np.zeros(self.n, dtype=np.int64)

    def _draw_map(self) -> Any:
        maps = self._maps
        if callable(maps):
            return maps(self.np_random)
        return maps[int(self.np_random.integers(len(maps)))]

    # ---- gymnasium API ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset the parallel env (same seed, same episode) and serve the first decision."""
        super().reset(seed=seed)
        if self._maps is not None or self._variants is not None:
            entry = self._draw_map() if self._maps is not None else self._map
            variant = None
            if self._variants is not None:
                variant = int(self.np_random.integers(len(self._variants)))
            self._bind(self._env_for(entry, variant))
            if seed is None:  # a fresh episode seed from the view's generator
                seed = int(self.np_random.integers(2**31))
        self.par.reset(seed=seed, options=options)
        self._acc[:] = 0.0
        self._tau[:] = 0.0
        self.decision_counts[:] = 0
        self._done = False
        self._ep_reward = 0.0
        self._invalid = 0  # actions outside the mask replaced this episode
        if self._track_intervals:
            self._reset_intervals()
        self._new_instant()
        return self._observation(), {
            "robot": self._current,
            "time": self._time,
            "action_mask": self.action_masks(),
            "invalid_actions": 0,
        }

    def step(self, action: Any):
        """Serve the current robot's decision; returns the next deciding robot's observation."""
        if self._done:
            raise RuntimeError("step() called on a finished episode; call reset()")
        i = self._current
        act = int(action)
        mask = self.par.action_mask(i)
        eff = act
        if not (0 <= act < self.m) or not mask[act]:
            if self._raise:
                raise ValueError(
                    f"{self._agents[i]} at t={self._time:.3f}: action {act} is not "
                    f"valid; valid actions: {np.flatnonzero(mask).tolist()} (mask "
                    f"with action_masks() / info['action_mask'], or pass "
                    f'invalid_action="keep", the default, for tools that sample without '
                    f"masks)"
                )
            eff = int(np.flatnonzero(mask)[0])
            self._invalid += 1
        self._goals[i] = act
        if intentions_at_once(self.par.sim):  # else the goal reaches the others later
            self._moves.append((i, self._vertex[i], eff))
        self.decision_counts[i] += 1
        reward = 0.0
        if self.attribution == "robot":
            reward = float(self._acc[i])
            self._acc[i] = 0.0
            self._tau[i] = self._time
        self._pos += 1
        truncated = False
        info: dict[str, Any] = {}
        if self._pos == len(self._queue):
            reward += self._advance()
            truncated = self._done
            if truncated:
                info["episode_metrics"] = scalar_metrics(self.par.summary())
        else:
            self._current = self._queue[self._pos]
        info["robot"] = self._current
        info["time"] = self._time
        info["action_mask"] = self.action_masks()
        info["invalid_actions"] = self._invalid
        return self._observation(), reward, False, truncated, info

    def set_interval_weight(self, weight: float) -> None:
        """Change ``reward_interval_weight`` from the next step on (a training loop's dual
        update, :func:`agents.train.train` ``interval_target``); the env must have been built
        with a weight > 0, so that it keeps the interval sums the term reads."""
        if self._env_interval:  # the env's term, in every cached parallel env
            for env in self._envs.values():
                env.episode_reward.set_interval_weight(weight)
            self.reward_interval_weight = float(weight)
            return
        if not self._track_intervals:
            raise ValueError(
                "set_interval_weight: build the env with reward_interval_weight > 0 "
                "(the interval sums are kept only then)"
            )
        if not (isinstance(weight, (int, float)) and np.isfinite(weight) and weight >= 0):
            raise ValueError(f"set_interval_weight({weight!r}): must be a finite number >= 0")
        self.reward_interval_weight = float(weight)

    def action_masks(self) -> np.ndarray:
        """The valid goals (bool, (m,), a fresh writable copy, as torch needs one) of the robot
        being served (sb3-contrib's protocol)."""
        return self.mask_view().astype(np.bool_)

    def mask_view(self) -> np.ndarray:
        """The same valid goals as a read-only view, no copy (for callers that copy it into
        their own buffer, such as :class:`agents.vec_env.PatrolVecEnv`)."""
        return self.par.action_mask(self._current).view(np.bool_)

    def render(self):
        return self.par.render()

    def close(self) -> None:
        self.par.close()

    # ---- bookkeeping --------------------------------------------------------------------------
    def _new_instant(self) -> None:
        view = self.par.view
        self._time = float(view.time)
        self._vertex = view.vertex
        self._queue = list(view.deciding)  # in id order
        self._pos = 0
        self._goals: dict[int, int] = {}
        self._moves: list[tuple[int, int, int]] = []
        self._current = self._queue[0] if self._queue else 0

    def _advance(self) -> float:
        """Apply the collected goals and advance the parallel env's core to the next decision
        instant (its ``apply_goals`` / ``advance`` layer: no per-step dicts or live metrics);
        return the "event" reward."""
        par = self.par
        t_dec = self._time
        par.apply_goals(self._goals)
        if self._sq_weight:
            t0, lv0 = float(par.sim.now), np.array(par.sim.last_visit, dtype=float)
        visits0 = par.sim.n_visits
        dt, r = par.advance()
        t = float(par.view.time)
        if self._sq_weight:
            r = r - self._sq_weight * squared_idleness_integral(
                lv0, np.asarray(par.sim.last_visit, dtype=float), t0, float(par.sim.now)
            ) / (self.m * self.config.env.idleness_scale**3)
        if self._visit_bonus:
            r = r + self._visit_bonus * (par.sim.n_visits - visits0) / (
                self.m * self.config.env.idleness_scale**2
            )
        if self._track_intervals:
            r = r + self._interval_term(par.sim.n_visits - visits0, float(par.sim.now))
        if self.average_reward:
            self._ep_reward += float(r.sum())
            r = r - self.reward_rate * dt
        out = 0.0
        if self.attribution == "robot":
            if self.time_gamma == 1.0:
                self._acc += r
            else:
                self._acc += r * self.time_gamma ** (t - self._tau)
        else:
            out = float(r.sum()) * (
                self.time_gamma ** (t - t_dec) if self.time_gamma != 1.0 else 1.0
            )
        self._new_instant()
        if par.done:
            self._done = True
            par.agents = []  # as PatrolEnv.step does at truncation
            if self._track_intervals and self._interval_form == "linear":
                self._update_reference(t)
            if self.attribution == "robot":
                out += float(self._acc.sum())
                self._acc[:] = 0.0
            if self.average_reward:
                rate = self._ep_reward / (self.n * t) if t > 0 else 0.0
                self.reward_rate = rate if self._episodes == 0 else 0.5 * (self.reward_rate + rate)
                self._episodes += 1
        return out

    def _reset_intervals(self) -> None:
        """Start the per-vertex interval sums of ``reward_interval_weight`` (after a reset)."""
        sim = self.par.sim
        self._iv_last = [float(x) for x in sim.last_visit]
        self._iv_seen = [bool(c) for c in sim.visit_count]
        self._iv_sum = [0.0] * self.m
        self._iv_cnt = [0] * self.m
        self._iv_from = [float(sim.now)] * self.m  # continuous form: integrated up to here

    def _interval_term(self, k: int, t1: float) -> float:
        """The average-idleness team term of a step that registered ``k`` visits and ended at
        ``t1``, in the experimental ``interval_form`` "linear" or "continuous" (see
        Experimental reward terms; the exact form is the env's reward term)."""
        scale = self.reward_interval_weight / (self.m * self.config.env.idleness_scale**2)
        if self._interval_form == "linear":
            return scale * self._linear_bonus(k)
        return -scale * self._interval_integral(k, t1)

    def _new_visits(self, k: int) -> list:
        """The last ``k`` entries ``(t, robot, vertex)`` of the simulator's visit log (the
        visits registered in the step just taken; none for k <= 0)."""
        if k <= 0:
            return []
        log = self.par.sim.visit_log
        if k > len(log):
            raise RuntimeError(
                f"reward_interval_weight: {k} visits in one step but the visit log keeps {len(log)}"
            )
        return log[len(log) - k :]

    def _linear_bonus(self, k: int) -> float:
        """Sum of ``g_v^2`` over the last ``k`` registered visits that close an interval, with
        ``g_v`` the reference mean interval of v (the linear form, see Rewards), updating the
        interval counts."""
        seen, icnt = self._iv_seen, self._iv_cnt
        ref = self._reference.get(id(self.par))
        total = 0.0
        for t, _, v in self._new_visits(k):
            if seen[v]:
                icnt[v] += 1
                g = ref[v] if ref is not None else t / icnt[v]
                total += g * g
            else:
                seen[v] = True
        return total

    def _update_reference(self, t: float) -> None:
        """End of an episode of the linear form: the reference mean intervals become the
        average (weight 1/2) of the previous ones and this episode's ``t / max(c_v, 1)``."""
        g = t / np.maximum(np.asarray(self._iv_cnt, dtype=float), 1.0)
        ref = self._reference.get(id(self.par))
        self._reference[id(self.par)] = g if ref is None else 0.5 * (ref + g)

    def interval_reference(self) -> np.ndarray | None:
        """The linear form's reference mean interval per vertex (s) for the current map entry,
        or None before the first finished episode (a copy)."""
        ref = self._reference.get(id(self.par))
        return None if ref is None else ref.copy()

    def _interval_integral(self, k: int, t1: float) -> float:
        """Integral from the previous step's end to ``t1`` of ``sum_v h_v(t)``,
        ``h_v = (S_v + t - last_v) / (c_v + 1)`` (the continuous form, see Rewards), updating
        the sums at the step's last ``k`` registered visits."""
        last, seen, isum, icnt = self._iv_last, self._iv_seen, self._iv_sum, self._iv_cnt
        start = self._iv_from
        total = 0.0
        for t, _, v in self._new_visits(k):
            a, lv, c = start[v], last[v], icnt[v]
            total += (isum[v] * (t - a) + 0.5 * ((t - lv) ** 2 - (a - lv) ** 2)) / (c + 1)
            if seen[v]:
                isum[v] += t - lv
                icnt[v] = c + 1
            else:
                seen[v] = True
            last[v] = t
            start[v] = t
        for v in range(self.m):
            a, lv = start[v], last[v]
            total += (isum[v] * (t1 - a) + 0.5 * ((t1 - lv) ** 2 - (a - lv) ** 2)) / (icnt[v] + 1)
            start[v] = t1
        return total

    def _observation(self) -> np.ndarray:
        j = self._current
        vec = self.par.observe(j)  # fresh arrays
        if self.graph_mode:
            if self._moves:
                patch_graph_intentions(vec, self._moves, j)
            return vec
        if self._moves:
            patch_intentions(vec, self.m, self._moves, j)
        if self.robot_id:
            vec = np.concatenate([vec, self._eye[j]])
        return vec
