"""The one protocol every patrol policy follows (:class:`Policy`), and the scripted
policies' shared base class.

A policy drives the whole team through the environment's public API::

    policy = baselines.make("CR")
    obs, infos = env.reset(seed=s)
    policy.reset(env, seed=s)
    while env.agents:
        obs, rew, term, trunc, infos = env.step(policy.act(obs, infos))

``reset(env, seed)`` binds the policy to an episode: it reads only ``env.unwrapped.view`` (the
read-only coordination channel of docs/model.md, :mod:`patrol_env.view`) plus its own memory, and draws
randomness only from ``self.rng``, a generator seeded by the episode seed (independent of the
environment's own generator, so the sensor noise of a seed is the same for every algorithm).

``act(observations, infos)`` returns one action per live agent: for a robot that is not deciding
its current goal ("keep going"), for each deciding robot, in id order, ``decide(i)``.  While one
``act`` call decides several robots at the same instant, ``self.intentions()`` already shows the
goals chosen earlier in the same call (the broadcast is instantaneous).
"""

from __future__ import annotations

import warnings
from collections.abc import Collection, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

AgentID = str


class ParameterError(ValueError):
    """A scripted policy's parameter of the wrong kind: names the policy, the parameter, the
    value and the kind it must have."""


def _integer(x: Any) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def _of_kind(default: Any, value: Any) -> tuple[bool, str]:
    """Whether ``value`` is of ``default``'s kind, and the kind in words."""
    if isinstance(default, bool):
        return isinstance(value, (bool, np.bool_)), "True or False"
    if isinstance(default, int):
        return _integer(value), "an integer"
    if isinstance(default, float):
        number = _integer(value) or isinstance(value, (float, np.floating))
        return number and value == value, "a number (not nan)"
    if isinstance(default, str):
        return isinstance(value, str), "a string"
    if isinstance(default, Mapping):
        return isinstance(value, Mapping), "a table (dict)"
    return True, "any value"


def check_params(
    policy: str,
    defaults: Mapping[str, Any],
    params: Mapping[str, Any],
    nullable: Collection[str] = (),
    per_robot: Collection[str] = (),
) -> None:
    """A policy's parameters are of the kind of their defaults: a bool default takes True or
    False, an int default an integer, a float default a real number (not nan), a str default a
    string, a dict default a mapping; a None default any value (the policy checks it).  The
    ``nullable`` parameters take None as well (a documented meaning of None, such as CGG's
    ``route_seed=None``: a route per episode seed), the ``per_robot`` ones a sequence of values
    of that kind, one per robot.  Raises :class:`ParameterError`.  The policy constructor
    applies this, so a study's dry run refuses what its runs would."""
    for name, value in params.items():
        default = defaults.get(name)
        if default is None or (value is None and name in nullable):
            continue
        if name in per_robot and isinstance(value, Sequence) and not isinstance(value, str):
            checks = [_of_kind(default, x) for x in value]
            ok = bool(checks) and all(c[0] for c in checks)
            must = f"{_of_kind(default, default)[1]} or a non-empty list of them, one per robot"
        else:
            ok, must = _of_kind(default, value)
        if not ok:
            raise ParameterError(
                f"{policy}: parameter {name} = {value!r}: must be {must} (default {default!r})"
            )


@runtime_checkable
class Policy(Protocol):
    """What every team policy (scripted baseline or learned model) provides.

    ``name`` is the algorithm name shown in summaries; ``action_mode`` the env ``action_mode``
    it needs ("neighbors" or "any").  Optional attributes read with a default:
    ``needs_observations`` (True; False lets :func:`patrol_env.rollout` skip building
    observation vectors) and ``env_options`` (``{}``; PatrolConfig fields an env needs to run
    the policy, e.g. a graph model's padded observation size).
    """

    name: str
    action_mode: str

    def reset(self, env: Any, seed: int | None = None) -> None:
        """Bind to ``env`` (a PatrolEnv or a wrapper of one) for a new episode."""

    def act(
        self, observations: dict[AgentID, Any], infos: dict[AgentID, dict]
    ) -> dict[AgentID, int]:
        """One action per live agent (its goal vertex)."""


def keep_going(infos: dict[AgentID, dict]) -> tuple[dict[AgentID, int], list[int]]:
    """Split a step's infos: the "keep going" actions of the robots that are not deciding
    (their current goal) and the ids of the deciding robots, ascending."""
    deciding = getattr(infos, "deciding", None)
    if deciding is not None:  # the env's own infos: no per-agent lookups
        names = infos.agents
        actions = dict(zip(names, infos.goals))
        for i in deciding:
            del actions[names[i]]
        return actions, deciding
    actions: dict[AgentID, int] = {}
    deciding = []
    for agent, info in infos.items():
        if info["decision"]:
            deciding.append(int(agent.rsplit("_", 1)[1]))
        else:
            actions[agent] = int(info["goal"])
    return actions, sorted(deciding)


def policy_rng(seed: int | None) -> np.random.Generator:
    """The policy's generator for an episode seed (a stream separate from the env's)."""
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng([int(seed), 0x9A7401])


class ScriptedPolicy:
    """Base class: subclasses set ``name`` and implement :meth:`decide` (and optionally
    :meth:`on_reset`).  Constructor keyword arguments are the algorithm's documented parameters;
    an unknown one raises TypeError naming it."""

    name = "BASE"
    #: the env ``action_mode`` the algorithm needs ("any" for goals reached by shortest path)
    action_mode = "neighbors"
    #: with ``action_mode = "any"``: only the reference's abandon handling needs goals that are
    #: not neighbours (an env with "neighbors" is accepted under ``abandon="decide"``)
    any_for_abandons = False
    #: scripted policies read the view, not the observation vectors (see patrol_env.rollout)
    needs_observations = False
    #: coordination messages the algorithm sends with each decision (each delays the robot's
    #: departure by ``message_delay``; none after an abandoned leg, as the reference's
    #: ``PatrolAgent::onGoalNotComplete`` sends none).  A policy that sends a variable number
    #: calls ``self.view.send(i, count)`` in :meth:`decide` instead or as well.
    messages_per_decision = 0
    #: documented, overridable parameters and their defaults
    defaults: dict[str, Any] = {}
    #: parameters that take None besides a value of their default's kind
    nullable: frozenset[str] = frozenset()
    #: parameters that take one value per robot (a sequence) besides one for the team
    per_robot: frozenset[str] = frozenset()

    #: the values of the ``abandon`` parameter of the policies that have one: None follows the
    #: env's config (the reference agent's loop: "reference", else "decide")
    ABANDON_RULES = ("reference", "decide")
    #: PatrolAgent::onGoalNotComplete's draws of a random neighbour while the new goal is the
    #: abandoned one (PatrolAgent.cpp:373-380: ``random_cnt++ < 10``)
    ABANDON_DRAWS = 10

    def __init__(self, **params: Any) -> None:
        unknown = sorted(set(params) - set(self.defaults))
        if unknown:
            raise TypeError(
                f"{self.name}: unknown parameter(s) {unknown}; known: {sorted(self.defaults)}"
            )
        check_params(self.name, self.defaults, params, self.nullable, self.per_robot)
        self.params = {**self.defaults, **params}
        for k, v in self.params.items():
            setattr(self, k, v)
        if self.params.get("abandon") not in (None, *self.ABANDON_RULES):
            raise ParameterError(
                f"{self.name}: parameter abandon = {self.params['abandon']!r}: must be None, "
                f"'reference' or 'decide'"
            )
        self.view = None
        self.rng = policy_rng(None)

    # -- protocol ------------------------------------------------------------------------------
    def reset(self, env: Any, seed: int | None = None) -> None:
        """Bind to ``env`` (a PatrolEnv or a wrapper of one) for a new episode."""
        mode = env.unwrapped.config.env.action.mode
        rule = self._abandon_rule(getattr(env.unwrapped.view, "world", None))
        if self.action_mode == "any" and mode != "any":
            if not self.any_for_abandons:
                raise ValueError(
                    f"{self.name} chooses goals anywhere on the graph: build the env "
                    f"with action_mode='any' (it has action_mode={mode!r})"
                )
            if rule == "reference" and self.params.get("abandon") is None:
                # the default follows the env: an env whose goals must be neighbours cannot
                # take the reference's goal after an abandon, so the robot decides again
                warnings.warn(
                    f"{self.name}: the env has action_mode={mode!r}, so an abandoned leg is "
                    f"followed by a new decision (abandon='decide'); build the env with "
                    f"action_mode='any' for the reference's handling (docs/baselines.md)",
                    stacklevel=2,
                )
                rule = "decide"
            elif rule == "reference":
                raise ValueError(
                    f"{self.name} handles abandoned legs as the reference does "
                    f"(abandon='reference'), "
                    f"which can send a robot to a vertex that is not a neighbour: build the "
                    f"env with action_mode='any' (it has action_mode={mode!r}), or pass "
                    f"abandon='decide'"
                )
        self.env = env
        self.view = env.unwrapped.view
        self.graph = self.view.graph
        self.n = self.view.n_robots
        self.m = self.view.n_vertices
        self.rng = policy_rng(seed)
        self._chosen: dict[int, int] = {}
        self.reference_abandon = rule == "reference"
        self.last_goal = [-1] * self.n  # the goal each robot was last sent to
        self.abandon_redraws = 0  # decisions after an abandon changed by the neighbour draws
        self.on_reset()

    def act(
        self, observations: dict[AgentID, Any], infos: dict[AgentID, dict]
    ) -> dict[AgentID, int]:
        """One action per agent (see the module docstring)."""
        self._chosen = {}
        actions, deciding = keep_going(infos)
        for i in deciding:
            g = int(self.decide(i))
            abandoned = self.view.leg_abandoned(i)
            if abandoned and self.reference_abandon:
                g = self.not_the_abandoned_goal(i, g)
            elif self.messages_per_decision and not abandoned:
                self.view.send(i, self.messages_per_decision)
            self._chosen[i] = g
            self.last_goal[i] = g
            actions[f"robot_{i}"] = g
        return actions

    # -- abandoned legs ------------------------------------------------------------------------
    def _abandon_rule(self, config) -> str:
        """The ``abandon`` parameter resolved against the env's world config: "reference" (the
        reference's ``onGoalNotComplete``) or "decide" (an ordinary decision from the vertex
        the robot left).  None: "reference" when the config models the reference agent's loop
        (``baselines.delivery.reference_agent_loop``: the ros, fork and ros_2014 presets), else
        "decide".  A policy without the parameter always decides."""
        if "abandon" not in self.params:
            return "decide"
        rule = self.params["abandon"]
        if rule is None:
            from baselines.delivery import reference_agent_loop

            return "reference" if reference_agent_loop(config) else "decide"
        return rule

    def not_the_abandoned_goal(self, i: int, goal: int) -> int:
        """``PatrolAgent::onGoalNotComplete`` after robot i abandoned its leg (PatrolAgent.cpp:
        363-395): while the new goal is the abandoned one, a random neighbour of the current
        vertex (the vertex the robot left, ``view.vertex``), at most ``ABANDON_DRAWS`` draws
        (``rand() % num_neigh``; here ``self.rng``).  The reference's second loop (any random
        vertex while the goal is both the abandoned one and the current vertex) cannot run:
        the abandoned goal is never the vertex the robot left."""
        prev = self.last_goal[i]
        if goal != prev:
            return goal
        nb = self.graph.neighbors[self.view.vertex[i]]
        draws = 0
        while goal == prev and draws < self.ABANDON_DRAWS:
            goal = int(nb[int(self.rng.integers(len(nb)))])
            draws += 1
        if goal != prev:
            self.abandon_redraws += 1
        return goal

    # -- for subclasses ------------------------------------------------------------------------
    def on_reset(self) -> None:
        """Initialise private memory for a new episode (called by :meth:`reset`)."""

    def decide(self, i: int) -> int:  # pragma: no cover - abstract
        """The goal vertex for deciding robot i (at ``self.view.vertex[i]``)."""
        raise NotImplementedError

    def intentions(self) -> list[int]:
        """Every robot's announced goal, including goals chosen earlier in this ``act`` call."""
        g = list(self.view.goal)
        for i, v in self._chosen.items():
            g[i] = v
        return g

    def argmax_random(self, values: np.ndarray | list[float], candidates: list[int]) -> int:
        """The candidate with the largest value, ties broken at random with ``self.rng``."""
        vals = np.asarray(values, dtype=np.float64)
        best = np.flatnonzero(vals >= vals.max() - 1e-12 * max(1.0, abs(vals.max())))
        k = best[0] if len(best) == 1 else best[int(self.rng.integers(len(best)))]
        return int(candidates[int(k)])
