"""PettingZoo parallel environment for multi-robot patrol with collective anomaly perception.

=====================  ============================================================
Import                 ``import patrol_env; env = patrol_env.make("office")``
Actions                Discrete(m): the goal vertex
Parallel API           Yes (``patrol_env.env(...)`` gives the AEC form)
Agents                 ``robot_0`` .. ``robot_{n-1}`` (default n = 8)
Action shape           ()
Action values          0 .. m-1, masked (0 .. max_vertices-1 with ``obs_mode="graph"``)
Observation shape      dict: ``observation`` (5m+1,) float32, ``action_mask`` (m,) int8;
                       ``obs_mode="graph"``: ``observation`` a dict (see below)
Observation values     see the table below
State                  ``env.state()`` in ``env.state_space`` (centralised critics)
Version                ``patrol_v0``
=====================  ============================================================

Description
-----------
n robots patrol an undirected graph (a built-in map, a patrolling_sim ``.graph`` file or a
networkx graph) to keep every vertex's idleness low.  Each registered visit takes a noisy binary
reading of an anomaly; each robot keeps a ternary belief (0, 1/2, 1) per vertex and fuses it
pairwise with every robot it meets within ``comm_range`` (at most once per ``comm_timeout`` per
pair).  Time is continuous and event-driven: ``step(actions)`` applies the goals of the robots at
a decision point, then advances simulated time to the next moment some robot reaches its goal and
must decide (several robots may decide at the same instant), or to the end of the episode.  The
model is specified in ``docs/model.md`` and ``docs/metrics.md``.

Action Space
------------
``Discrete(m)``: the goal vertex, reached along the shortest path without stopping in between.
A deciding robot's ``action_mask`` allows the neighbours of its vertex (``action_mode="neighbors"``,
the default) or every other vertex (``action_mode="any"``).  A robot that is not deciding has
exactly one valid action, its current goal ("keep going"); its action is ignored.  An integer
action of a deciding robot outside its mask is replaced by the lowest valid action and counted
(``invalid_actions`` in the infos; ``invalid_action="keep"``, the default, so that every
action of the action space is accepted, as Gymnasium's and PettingZoo's checkers and samplers
that ignore masks expect); ``invalid_action="raise"`` makes it an :class:`ActionError` (a
``ValueError``) naming the robot, the action and the valid set, for debugging a policy.
Non-integers and unknown agent names always raise, and a rejected step changes nothing
(``docs/robustness.md``).

Observation Space
-----------------
``{"observation": Box(5m+1,) float32, "action_mask": Box(0, 1, (m,), int8)}``; ``observation``:

=============  ==========  ================================================================
Slice          Range       Field
=============  ==========  ================================================================
[0, m)         {0, 1}      one-hot of the robot's vertex (the last vertex it reached)
[m, 2m)        {0, 1}      one-hot of the robot's current goal (its vertex while deciding)
[2m, 3m)       [0, inf)    shared idleness ``t - last_visit(v)`` / ``idleness_scale``
[3m, 4m)       {-1, 0, 1}  the robot's own beliefs as codes (-1 = 0, 0 = 1/2, +1 = 1)
[4m, 5m)       [0, n-1]    number of OTHER robots whose goal (intention) is v
5m             [0, 1]        episode time / ``duration``
=============  ==========  ================================================================

``obs_knowledge="channels"`` (the honest observation; default ``"team"``, the oracle one) builds
the idleness ``[2m, 3m)`` and the intentions ``[4m, 5m)`` (graph mode also the robots present)
from what each robot knows through the coordination messages and its sight
(:mod:`patrol_env.sim.knowledge`; docs/env.md, "The honest observation").

``obs_mode="graph"`` (default ``"flat"``): ``observation`` is instead a dict of ``Box`` spaces,
padded to ``max_vertices`` (default m) with a validity mask so that one policy fits several maps
(:mod:`patrol_env.graph_obs`): ``nodes`` (V, 6) per-vertex features (shared idleness, own belief,
other robots standing there, other robots' goals there, own vertex, own goal), ``edges`` (V, V)
edge lengths as cruise-speed travel times in idleness units (0 = no edge), ``node_mask`` (V,),
``robot`` (robot index, team size) and ``time`` (t / duration); ``obs_visit_stats=True`` adds
two columns to ``nodes`` (each vertex's mean completed revisit interval so far and the weight
``1/(c+1)`` of its next one).  The action space is then ``Discrete(max_vertices)``; padding
vertices are never valid.

State
-----
``env.state()`` (a float32 vector in ``env.state_space``, finite bounds; the same under the
honest observation: a centralised critic may keep the full state) holds what no robot sees:
every vertex's true idleness, every robot's position as (edge start, edge end, progress)
one-hots and fraction (start = end while standing), its goal and its beliefs, and the time
(:mod:`patrol_env.state`).  TorchRL's ``PettingZooWrapper(..., return_state=True)`` reads it.

Rewards
-------
``reward="idleness"`` (default, a team reward given to every robot): minus the time integral over
the step of the mean instantaneous idleness, divided by ``idleness_scale**2`` (so the episode
return is ``-duration * time_avg_idleness / idleness_scale**2``).  ``reward="visit"``: each robot
gets the idleness (/ ``idleness_scale``) of every vertex it visits.  ``"none"``: 0.  Optional
team terms: ``reward_f_weight * (F(t) - F(t_prev))``, ``reward_consensus_bonus`` once, when
consensus is first reached, and the average-idleness term of ``reward_interval_weight`` w:
each visit that closes a revisit interval pays ``-w * duration / (m * idleness_scale**2)``
times the change of the sum of the vertices' mean intervals, so the episode's terms sum to
``-w * duration / idleness_scale**2 * avg_idleness`` (:mod:`patrol_env.reward`).

Starting State
--------------
Robots stand at their start vertices (given, from patrolling_sim ``initial_poses.txt``, or spread
by farthest-point sampling from vertex 0, or ``start_vertices="random"``: distinct vertices drawn
from the episode generator at every reset), each start vertex is the first visit at t = 0 and is
measured then; all beliefs start at 1/2; every robot decides at t = 0.

``reset(seed, options={"start_vertices": [...] or "random", "anomalies": [...] or "random"})``
overrides them for that episode only (the next reset without options uses the config again);
other option keys are ignored with a warning (PettingZoo's API test passes one).

Episode End
-----------
* Termination: a robot's failure (``failures``, ``failure_rate``; docs/model.md, "Robot
  failures"): its agent terminates in the step in which the robot fails and leaves
  ``agents`` (``possible_agents`` is unchanged); no action is needed for it afterwards (one
  given is ignored).  Every step's five dicts (observations, rewards, terminations,
  truncations, infos) hold every possible agent, failed ones included, so that no library
  fills a missing entry (with NaN): a failed robot's observation is finite (it reads its
  frozen beliefs and the team's idleness), its mask has exactly one valid action (its last
  goal), its reward is the team reward (0 with ``reward="visit"``), its ``terminations``
  entry is True from the step in which it fails on and its ``truncations`` entry False.
  PettingZoo's ``parallel_api_test`` accepts this (it warns that a dead agent was given
  entries); the AEC form (:mod:`patrol_env.aec`) drops the agent after its final
  ``step(None)``, as its API test requires.  With ``failure_recovery_time`` the agent rejoins
  ``agents`` in the step in which the robot comes back, deciding.  (PettingZoo's
  ``parallel_api_test`` forbids agents that come back, so it passes with failures but
  without ``failure_recovery_time``.)  In the other robots'
  observations, in ``state()`` and in the graph observation a failed robot reads like an
  absent one: it is not in the intention counts ``[4m, 5m)`` (nor the graph counts), and its
  state block is all zeros.  When every robot has failed the episode runs on to ``duration``.
* Truncation: simulated time reaches ``duration`` (default 3600 s); ``agents`` becomes empty.

Arguments
---------
``patrol_env.make(map="office", render_mode=None, **options)``; options are the fields of
:class:`patrol_env.config.PatrolConfig` (all validated at construction):

======================  =========  ==========================================================
Option                  Default    Meaning
======================  =========  ==========================================================
n_robots                8          team size
start_vertices          None       one per robot, the default rule, or "random"
anomalies               None       vertices; None = farthest from vertex 0; "random"
noise                   0.0        sensor flip probability
comm_range              5.0        belief exchange range (m)
comm_timeout            30.0       per-pair time between exchanges (s)
exchange_loss           0.0        drop probability of each exchange attempt
message_loss            0.0        drop probability per message and receiver (agent_loop)
duration                3600.0     episode length (s)
speed / accel           1.0 / 0.5  trapezoidal profile (m/s, m/s^2)
turn_rate               1.0        rad/s at each goal
fidelity                graph      preset: "graph", "ros", "fork" or "ros_2014"
start_jitter            1.0        first departure waits U(0, start_jitter) (s)
message_delay           0.2        departure wait per coordination message sent (s)
decision_delay          0.0        plain extra wait at each goal (s)
turn_accel              0 / 0.75   angular acceleration limit (graph / ros; 0 = none)
goal_tolerance          0 / 0.40   goal reached this far before it along the path (m)
interference_mode       pause/ros  "none", "pause" in place (2 m, 0.5 s, 10 s), the ROS
                                   cancel-brake-resend, or the 2014 count "until_apart"
visit_on_pass           False      vertices passed on the way register visits
failures                ()         scheduled robot failures: (time s, robot id) pairs
failure_rate            0.0        random failures per robot per hour
failure_mode            stop       "stop" (halts, stays an obstacle) or "vanish"
failure_recovery_time   None       a failed robot comes back after this many s (None: never)
action_mode             neighbors  "neighbors" or "any"
reward                  idleness   "idleness", "visit", "none"
obs_mode                flat       "flat" or "graph"
max_vertices            None       graph padding size (>= m; None = m)
======================  =========  ==========================================================

``infos[agent]`` holds flat numbers only (so that TorchRL and other wrappers can stack them):
``decision`` (must choose now), ``time``, ``elapsed`` (simulated seconds this step), ``vertex``,
``goal``, and every numeric live team metric as a float, :data:`UNDEFINED` (-1.0) where not
defined yet (``avg_idleness``,
``worst_idleness``, ``time_avg_idleness``, ``longest_gap``, ``vertices_not_revisited``,
``system_error``, ``f_score``, ``f_score_quorum``, ``consensus_time``, ``tp_consensus``,
``fp_consensus``, ``algebraic_connectivity``, ``exchanges``, ... see ``docs/metrics.md``).
``env.unwrapped.metrics()`` returns the full dict (None where undefined, nested entries such as
``belief_counts``).  -1.0 rather than NaN because NaN is not equal to itself, so checkers that
compare two runs' infos (PettingZoo's seed tests) fail on it, and stacked arrays and tensors
stay finite; every metric that can be undefined is >= 0 once defined (``avg_idleness``,
``worst_idleness``, ``pooled_idleness_mean``, ``pooled_idleness_std`` before the first revisit,
``consensus_time`` before consensus).  ``make(..., info_metrics="end")`` (default ``"step"``; ``"end"`` with ``api="agilerl"``) puts the team
metrics only in the infos of ``reset`` and of the episode's last step; the other steps' infos
hold the five per-robot entries (their keys differ, so stacking wrappers such as TorchRL's
need the default).  Observations and trajectories are the same; the metrics stay exact
whenever ``env.unwrapped.metrics()`` is read.

The infos and observations are made when read (``docs/results/perf-marl-path.md``): both
are dicts (:class:`StepInfos`, :class:`StepObservations`) whose per-agent entries are created
on first lookup, each agent's info a dict (:class:`AgentInfo`) whose five per-robot entries are
snapshots taken with the step and whose team metrics are converted once per step, for all
agents, on the first read of one of them.  So a step costs the same whatever the team size
when a caller reads only the deciding robots (``infos.deciding`` lists them; ``infos.goals``
every robot's goal).  Read the team metrics before the next ``step``/``reset``: a later read
raises :class:`StaleInfoError` instead of returning another step's values (copy an info with
``dict(info)`` to keep it; the per-robot entries and the observation arrays stay readable).
A flat observation row is built on the first lookup of its agent, from a snapshot the step
takes of what the rows share (the idleness row, the beliefs), so its values are those of its
step however late it is read.
``env.unwrapped.view`` is the read-only coordination view for scripted
policies (:mod:`patrol_env.view`).  ``env.unwrapped.step_mode = "light"`` (set by
:func:`patrol_env.rollout` for policies that read only the view) skips the observation vectors
(``None``) and the per-step metrics (the infos carry them only at the last step); the
trajectories are identical.

Version History
---------------
The env's id is ``patrol_v0`` (``metadata["name"]``; the single-agent decision view registered
with Gymnasium is ``patrol_env/PatrolDecision-v0``).  No change so far has bumped it, so every
entry below is ``v0``, dated by the day it reached the main branch.  From here on ``patrol_v0``
is the env as of 2026-12-25 with all of the entries below; a change that gives other
observation values or layouts, actions, rewards or info keys for the same config and seed
raises the number (``patrol_v1``, ...), and an entry says what it changed.  Options that are
off by default and leave every default trajectory and value as it was (the fingerprints of
``tests/test_fingerprints.py``) are listed without a bump.

* v0, 2026-12-13, first release.  Observation: the flat ``(5m+1,)`` vector of the table above
  and the ``(m,)`` int8 ``action_mask``.  Action: ``Discrete(m)``, the goal vertex, masked to
  the neighbours (``action_mode="neighbors"``) or every other vertex (``"any"``); an action
  outside the mask raised ``ValueError`` (``invalid_action="keep"`` replaced and counted it).
  Reward: ``"idleness"``, ``"visit"``, ``"none"`` and the ``reward_f_weight`` /
  ``reward_consensus_bonus`` team terms, as in "Rewards" above (unchanged since).  Infos: a
  nested ``metrics`` dict per agent.  ``step_mode = "light"`` for scripted rollouts.
* v0, 2026-12-15.  Infos: flat numeric scalars (NaN where a metric is undefined) instead of
  the nested dict, which ``env.metrics()`` returns; the ``longest_gap`` metric.  New:
  ``state()`` / ``state_space``, ``reset(options=...)`` with ``start_vertices`` /
  ``anomalies`` and ``start_vertices="random"``, ``obs_mode="graph"`` (``nodes`` (V, 6),
  ``edges``, ``node_mask``, ``robot``, ``time``) with ``max_vertices``.  Flat observation,
  actions and rewards unchanged, no trajectory changed.
* v0, 2026-12-17.  ``make(..., info_metrics="step"|"end")`` (default ``"step"``: infos as
  before).  Opt-in ``obs_visit_stats``: two more graph ``nodes`` columns (mean completed
  revisit interval, ``1/(c+1)``).  Same values and trajectories with the defaults.
* v0, 2026-12-19.  Infos and observations are dicts whose per-agent entries are made when
  read, with the same values (:class:`StaleInfoError` for team metrics read after the next
  step); ``state()`` positions on legs from rest points fixed (no vertex -1; progress a
  fraction of the whole edge).  Robot failures (``failures``, ``failure_rate``,
  ``failure_mode``, ``recovery_time``, off by default): a failed robot's agent terminates,
  it counts in no other robot's intention column (flat ``[4m, 5m)``, graph ``nodes[:, 3]``)
  and its state block is zeros; infos ``robots_remaining``, ``robot_failures``.  Message and
  exchange loss (off by default): infos ``exchanges_lost``, ``messages_lost``.  The meeting
  mechanisms of the ``ros`` presets: infos ``meeting_time``, ``meeting_time_per_robot_hour``,
  ``narrow_yields``, ``recoveries``, ``stalls`` (the ``ros`` and ``fork`` trajectories on maps
  with single-lane passages changed; ``graph`` and the office fingerprints did not).  Opt-in
  ``obs_idleness="known"`` (graph ``nodes[:, 0]`` from each robot's own table).
* v0, 2026-12-25.  Action: ``invalid_action="keep"`` is the default (an action outside the
  mask is replaced by the lowest valid one and counted in ``invalid_actions``; ``"raise"``
  before).  Infos: undefined team metrics are -1.0 (:data:`UNDEFINED`), not NaN.  Agents: a
  failed robot stays in every step dict (it left them before); the AEC form drops it after its
  last ``step(None)``.  ``reset`` options take integer vertex ids only.  ``make(...,
  api="agilerl")``.  Same trajectories for valid actions.
* v0, 2026-12-25.  Observation: the same values and layouts, now written by one encoder
  (:mod:`patrol_env.encode`: the flat row's named slices ``FlatLayout``, the graph ``nodes``
  columns, the state), whose layout is ``LAYOUT_VERSION`` 1; saved models record it in
  ``env_config.json`` (``observation_layout``) and a model of another layout is refused on
  load.  The lazy per-agent dicts moved to :mod:`patrol_env.env_views` (same entries).
* v0, 2026-12-25.  Options: ``recovery`` is ``planner_recovery``, ``recovery_time`` is
  ``failure_recovery_time`` and ``robot_radius`` is ``stage_radius``; the former names still
  load (``make``, ``--set``, ``from_dict``, saved configs) and an error names the option as
  written.  Observation, actions, rewards, infos and trajectories unchanged.
* v0, 2026-12-25.  Opt-in ``obs_knowledge="channels"``, the honest observation (flat and
  graph, the batched env and the library wrappers): the idleness, intention and (graph)
  robots-present columns from what each robot learnt through the coordination messages and
  its sight (:mod:`patrol_env.sim.knowledge`); same layouts, and with the default ``"team"``
  the same values and trajectories.  ``patrol-env train``, ``evaluate`` and ``python -m
  agents.mappo`` default to it.
* v0, 2026-12-25.  Opt-in reward term ``reward_interval_weight`` (the average-idleness term
  the decision view paid as its own, now the env's: the view passes its keyword through,
  with the same rewards); with the default 0 the same rewards.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from patrol_env import validate
from patrol_env.config import PatrolConfig
from patrol_env.encode import Constants, FlatLayout, Snapshot
from patrol_env.env_views import (  # noqa: F401 - ROBOT_INFO_KEYS, UNDEFINED, StaleInfoError
    ROBOT_INFO_KEYS,  # and info_scalars are imported from here by the batched env and others
    UNDEFINED,
    AgentInfo,
    FlatRows,
    StaleInfoError,
    StepInfos,
    StepObservations,
    StepRecord,
    info_scalars,
)
from patrol_env.graph_obs import GraphObservation
from patrol_env.maps import PatrolGraph, resolve_map
from patrol_env.reward import EpisodeReward
from patrol_env.sim.core import PatrolSim
from patrol_env.sim.placement import default_anomalies, default_start_vertices
from patrol_env.state import build_state, state_space
from patrol_env.view import CoordinationView

AgentID = str
#: keys of ``reset(options=...)``
RESET_OPTIONS = ("start_vertices", "anomalies")
#: values of ``make(..., info_metrics=...)``: when the infos carry the live team metrics
INFO_METRICS = ("step", "end")
#: values of ``make(..., api=...)``: the conventions the parallel env is given in
APIS = ("pettingzoo", "agilerl")


def _vertex_ids(value: object, option: str, m: int) -> tuple[int, ...]:
    """A reset option's vertex ids: a sequence of integers (Python or numpy; not bools,
    floats or strings), else a ValueError naming the option."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        ok = False
    else:
        value = list(value)
        ok = all(validate.is_integer(v) for v in value)
    if not ok:
        raise ValueError(
            f"reset option {option}={value!r}: must be 'random' or a list of vertex ids "
            f"(integers in 0..{m - 1})"
        )
    return tuple(int(v) for v in value)


def knowledge_mode(config) -> str | None:
    """What the simulator keeps of each robot's team knowledge for this observation
    (:mod:`patrol_env.sim.knowledge`): "channels" (``obs_knowledge="channels"``), "known"
    (``obs_idleness="known"``: the idleness table alone) or None."""
    obs = config.env.observation
    if obs.knowledge == "channels":
        return "channels"
    if obs.idleness == "known" and obs.mode == "graph":
        return "known"
    return None


class ActionError(ValueError):
    """An action ``step`` cannot use: names the robot, the action and what would be valid."""


def _short(x: object, limit: int = 80) -> str:
    try:
        r = repr(x)
    except ValueError:  # an int beyond Python's str-conversion limit
        return f"<int of {x.bit_length()} bits>"  # type: ignore[attr-defined]
    return r if len(r) <= limit else r[:limit] + "..."


def _as_action(agent: str, act: object, now: float) -> int:
    """``act`` as a Python int: Python and numpy integers and 0-d integer arrays; anything else
    (floats even when integral, strings, bytes, bools, None, sequences, complex) raises."""
    if type(act) is int:  # the common case first (bool is a subclass, not this type)
        return act
    if isinstance(act, np.ndarray) and act.ndim == 0 and act.dtype.kind in "iu":
        act = act.item()
    if isinstance(act, (int, np.integer)) and not isinstance(act, (bool, np.bool_)):
        return int(act)
    raise ActionError(
        f"{agent} at t={now:.3f}: action {_short(act)} ({type(act).__name__}) "
        f"is not an integer vertex id (use a Python or numpy integer)"
    )


class PatrolEnv(ParallelEnv):
    """Multi-robot patrol with collective perception (see the module docstring)."""

    metadata = {
        "name": "patrol_v0",
        "render_modes": ["rgb_array", "human"],
        "render_fps": 4,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        graph: PatrolGraph,
        config: PatrolConfig,
        render_mode: str | None = None,
        info_metrics: str = "step",
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r}: must be None or one of "
                f"{self.metadata['render_modes']}"
            )
        if info_metrics not in INFO_METRICS:
            raise ValueError(
                f"info_metrics={info_metrics!r}: must be one of {INFO_METRICS} "
                f'("step": the team metrics in every step\'s infos; "end": '
                f"only in the reset's and the last step's)"
            )
        #: "step" (default) or "end": which infos carry the live team metrics
        self.info_metrics = info_metrics
        config.check_against(graph.n_vertices, graph.name)
        self.graph = graph
        self.config = config
        self.render_mode = render_mode
        # the env layer reads its own layer, the simulator only the world (docs/architecture.md)
        world, layer = config.world, config.env
        n, m = world.n_robots, graph.n_vertices
        self.n_vertices = m
        fixed = isinstance(world.start_vertices, tuple)
        starts = world.start_vertices if fixed else default_start_vertices(graph, n)
        given = world.anomalies.vertices
        anomalies = (
            None
            if given == "random"
            else (given if given is not None else default_anomalies(graph))
        )
        #: the config's start vertices and anomalies (None: drawn at reset), restored by every
        #: reset without options
        self._default_starts = starts if world.start_vertices != "random" else None
        self._default_anomalies = anomalies
        self.sim = PatrolSim(
            graph,
            world,
            starts,
            anomalies,
            record_series=layer.recording.series,
            record_trajectories=layer.recording.trajectories,
            knowledge=knowledge_mode(config),
        )
        self.view = CoordinationView(self.sim, config)
        self.possible_agents = [f"robot_{i}" for i in range(n)]
        self.agents: list[AgentID] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        #: the flat observation's named slices (:class:`patrol_env.encode.FlatLayout`)
        self.flat_layout = FlatLayout(m)
        self._consts = Constants.of_configs([config])
        low, high = self.flat_layout.bounds(n)
        self._graph_obs = (
            GraphObservation(graph, config) if layer.observation.mode == "graph" else None
        )
        n_act = self._graph_obs.V if self._graph_obs is not None else m
        obs_space = spaces.Dict(
            {
                "observation": (
                    self._graph_obs.space
                    if self._graph_obs is not None
                    else spaces.Box(low, high, dtype=np.float32)
                ),
                "action_mask": spaces.Box(0, 1, (n_act,), dtype=np.int8),
            }
        )
        self._obs_spaces = {a: obs_space for a in self.possible_agents}
        self._act_spaces = {a: spaces.Discrete(n_act) for a in self.possible_agents}
        #: the centralised state's space (see :mod:`patrol_env.state`)
        self.state_space = state_space(m, n, world.duration, layer.idleness_scale)
        #: the reward (patrol_env/reward.py), from the env config's reward layer
        self._reward = EpisodeReward(layer, n, m, world.duration)
        # masks, built once, read-only: choice masks per vertex and "keep going" one-hots
        eye = np.eye(m, dtype=np.int8)
        if layer.action.mode == "neighbors":
            choice = np.zeros((m, m), dtype=np.int8)
            for v, nb in enumerate(graph.neighbors):
                choice[v, list(nb)] = 1
        else:
            choice = 1 - eye
        if n_act > m:  # graph mode padded to max_vertices: padding vertices are never valid
            choice = np.pad(choice, ((0, n_act - m), (0, n_act - m)))
            eye = np.pad(eye, ((0, n_act - m), (0, n_act - m)))
        choice.flags.writeable = False
        eye.flags.writeable = False
        self._choice = choice
        self._keep = eye
        self._valid = [tuple(int(x) for x in np.flatnonzero(row)) for row in choice]
        self._choice_rows = list(choice)  # row views, indexed by vertex without numpy calls
        self._keep_rows = list(eye)
        self._obs_dim = self.flat_layout.size
        self._renderer = None
        #: "full" (default): every step builds observations and the live metrics dict.
        #: "light": observations are None and infos carry ``metrics`` only at the last step;
        #: used by :func:`patrol_env.rollout` for policies that read only the view.
        self.step_mode = "full"
        #: counts steps and resets: lazy team metrics check that the env has not moved on
        self._step_token = 0
        self.np_random, _ = seeding.np_random(None)

    # ---- spaces ---------------------------------------------------------------------------
    def observation_space(self, agent: AgentID) -> spaces.Space:
        return self._obs_spaces[agent]

    def action_space(self, agent: AgentID) -> spaces.Space:
        return self._act_spaces[agent]

    # ---- episode --------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode; the same seed, config and options give identical episodes.

        ``options`` (for this episode only): ``start_vertices`` (one vertex per robot, or
        ``"random"``: distinct vertices drawn from the episode generator) and ``anomalies``
        (vertex ids, or ``"random"``: ``n_anomalies`` vertices drawn at reset).  A key close to
        one of these (a typo) is a ValueError; other keys are ignored.
        """
        self.start_episode(seed, options)
        rec = StepRecord(self, 0.0, True)
        return self._observations(rec), StepInfos(rec)

    def start_episode(self, seed: int | None = None, options: dict | None = None) -> None:
        """``reset`` without building observations and infos (the batched env's reset)."""
        if seed is not None:
            seed = validate.seed(seed, "reset(seed=...)")
        if options is not None and not isinstance(options, Mapping):
            raise validate.fail("reset(options=...)", options, "None or a dict")
        opts = dict(options or {})
        for key in set(opts) - set(RESET_OPTIONS):
            # a near miss of a known key is a typo: an error; other keys (PettingZoo's API
            # test passes arbitrary ones) are ignored
            close = difflib.get_close_matches(str(key), RESET_OPTIONS, n=1, cutoff=0.75)
            if close:
                raise ValueError(
                    f"reset(options=...): unknown key {key!r}; did you mean "
                    f"{close[0]!r}? (known: {list(RESET_OPTIONS)})"
                )
        sim = self.sim
        starts = self._reset_starts(opts.get("start_vertices"), draw=False)
        anomalies = (
            self._reset_anomalies(opts["anomalies"])
            if "anomalies" in opts
            else self._default_anomalies
        )
        # every argument checked: from here on the reset changes the env
        self._step_token += 1
        if seed is not None or not hasattr(self, "_seeded"):
            self.np_random, _ = seeding.np_random(seed)
            self._seeded = True
        if starts is None:  # drawn from the episode generator
            starts = self._reset_starts(opts.get("start_vertices"))
        sim.place(starts, anomalies)
        self.sim.reset(self.np_random)
        self.agents = list(self.possible_agents)
        self._t_prev = 0.0
        self._reward.start(self.sim)

    def step(self, actions: dict[AgentID, int]):
        """Apply the deciding robots' goals, then advance to the next decision point.

        Every action is checked before any is applied (a rejected step changes nothing, so a
        retry with other actions works): ``actions`` must map agent names to integer vertex ids
        (Python or numpy integers, 0-d integer arrays); an unknown agent name, a non-integer
        action (2.7, "3", True, None, ...) or a missing action of a deciding robot raises
        :class:`ActionError`.  Actions of robots that are not deciding are ignored.
        """
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset()")
        sim = self.sim
        if not isinstance(actions, Mapping):
            raise ActionError(
                f"step() needs a dict agent -> action, got "
                f"{type(actions).__name__}: {_short(actions)}"
            )
        # whole-dict checks at C speed; the per-action Python work is the deciding robots'
        if not isinstance(actions, dict) or not actions.keys() <= self._index.keys():
            unknown = [a for a in actions if a not in self._index]
            if unknown:
                raise ActionError(
                    f"step(): unknown agent(s) {_short(unknown)}; the agents "
                    f"are robot_0 .. robot_{len(self.possible_agents) - 1}"
                )
        now = sim.now  # Python ints pass as they are; anything else is converted or refused
        if set(map(type, actions.values())) <= {int}:
            values = actions
        else:
            values = {a: x if type(x) is int else _as_action(a, x, now) for a, x in actions.items()}
        goals = {}
        for i in sim.pending:
            agent = self.possible_agents[i]
            if agent not in values:
                raise ActionError(f"{agent} must decide at t={sim.now:.3f} but got no action")
            goals[i] = values[agent]
        self.apply_goals(goals)
        self._step_token += 1
        elapsed, rew = self.advance()
        done = sim.done
        rewards = dict(zip(self.possible_agents, rew.tolist()))
        if self.step_mode == "light":
            obs = dict.fromkeys(self.possible_agents)
            infos = StepInfos(StepRecord(self, elapsed, done))
        else:
            rec = StepRecord(self, elapsed, done or self.info_metrics == "step")
            obs = self._observations(rec)
            infos = StepInfos(rec)
        if sim.robot_failures:  # robot failures: terminate the failed, rejoin the recovered
            terms, truncs = self._failure_ends(done)
        else:
            terms = dict.fromkeys(self.possible_agents, False)
            truncs = dict.fromkeys(self.possible_agents, done)
        if done:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terms, truncs, infos

    def _failure_ends(self, done: bool) -> tuple[dict, dict]:
        """Terminations and truncations of a step under robot failures, for every possible
        agent: an agent whose robot is failed is terminated (from the step in which it fails
        on) and leaves ``agents``; a recovered robot's agent rejoins them (not terminated)."""
        alive = self.sim.alive
        self.agents = [a for i, a in enumerate(self.possible_agents) if alive[i]]
        terms = {a: not alive[i] for i, a in enumerate(self.possible_agents)}
        truncs = {a: done and not t for a, t in terms.items()}
        return terms, truncs

    @property
    def done(self) -> bool:
        """Whether the episode has reached its end (truncation at ``duration``)."""
        return self.sim.done

    @property
    def episode_reward(self) -> EpisodeReward:
        """The reward computation of this env (:mod:`patrol_env.reward`, built from
        ``config.env.reward``); a learner may change its average-idleness weight between steps
        (``episode_reward.set_interval_weight``)."""
        return self._reward

    # ---- the thin layer over the core (also used by agents.PatrolDecisionEnv) ---------------
    def apply_goals(self, goals: dict[int, int]) -> None:
        """Validate, then apply, the goals of deciding robots (robot id -> vertex).

        All goals are checked first; on an error none is applied.  With
        ``invalid_action="keep"`` an integer that is not a valid goal is replaced by the lowest
        valid one and counted; a non-integer always raises."""
        self.apply_checked(self.check_goals(goals))

    def check_goals(
        self, goals: dict[int, int], builder: str = "make"
    ) -> list[tuple[int, int, bool]]:
        """The checks of :meth:`apply_goals`, changing nothing: (robot, goal, replaced) per
        goal, for :meth:`apply_checked` (the batched env checks every episode first; its
        errors name ``builder``, the function the user called)."""
        sim = self.sim
        pending = sim.pending if len(goals) < 2 else set(sim.pending)
        checked: list[tuple[int, int, bool]] = []
        for i, act in goals.items():
            if i not in pending:
                raise ActionError(
                    f"robot_{i} is not at a decision point at t={sim.now:.3f} "
                    f"(deciding: {sorted(pending)})"
                )
            act = _as_action(f"robot_{i}", act, sim.now)
            v = sim.vertex[i]
            if 0 <= act < self.n_vertices and self._choice[v, act]:
                checked.append((i, act, False))
            elif self.config.env.action.invalid == "raise":
                raise ActionError(
                    f"robot_{i} at vertex {v}, t={sim.now:.3f}: action {_short(act)} "
                    f"is not valid; valid actions: {list(self._valid[v])} "
                    f'({builder}(..., invalid_action="keep"), the default, replaces an '
                    f"invalid action by the lowest valid one instead)"
                )
            else:
                checked.append((i, self._valid[v][0], True))
        return checked

    def apply_checked(self, checked: list[tuple[int, int, bool]]) -> None:
        """Apply goals returned by :meth:`check_goals` (in that order)."""
        sim = self.sim
        for i, act, replaced in checked:
            if replaced:
                sim.count_invalid_action()
            sim.decide(i, act)

    def advance(self) -> tuple[float, np.ndarray]:
        """Advance the core to the next decision point; (elapsed seconds, rewards (n,))."""
        sim = self.sim
        t_prev = sim.now
        i_prev = sim.idleness_integral()
        sim.advance()
        return sim.now - t_prev, self._reward.step(sim, i_prev)

    def observe(self, i: int):
        """Robot i's ``observation``: the vector of the module docstring's table, or in graph
        mode the dict of :mod:`patrol_env.graph_obs`."""
        if self._graph_obs is not None:
            return self._graph_obs.observe(self.sim, i)
        return self._flat_rows().row(i).copy()

    def action_mask(self, i: int) -> np.ndarray:
        """Robot i's int8 action mask (read-only)."""
        sim = self.sim
        return self._choice[sim.vertex[i]] if i in sim.pending else self._keep[sim.goal[i]]

    def _observations(self, rec: StepRecord | None = None) -> dict[AgentID, dict]:
        """Every robot's observation dict (:class:`StepObservations`).  Flat: each row a fresh
        array, made on the first lookup of its agent from the step's snapshot
        (:class:`FlatRows`: the per-step work does not grow with the rows nobody reads);
        the masks are rows of the read-only tables built in ``__init__``, picked when an
        agent's entry is first looked up."""
        if rec is None:
            rec = StepRecord(self, 0.0, False)
        if self._graph_obs is not None:
            return StepObservations(self._graph_obs.observe_all(self.sim), self, rec)
        return StepObservations(self._flat_rows(), self, rec)

    def _flat_rows(self) -> FlatRows:
        """The flat rows of the current step (the encoder's snapshot now, rows written when
        first read)."""
        return FlatRows(self.flat_layout, Snapshot.take([self.sim], self._consts, knowledge=True))

    def _mask_of(self, rec: StepRecord, i: int) -> np.ndarray:
        """Robot i's action mask at the step of ``rec`` (a read-only table row)."""
        return (
            self._choice_rows[rec.vertex[i]] if i in rec.pending else self._keep_rows[rec.goal[i]]
        )

    def _infos(self, metrics: dict | None, elapsed: float) -> dict[AgentID, dict]:
        """Every agent's info as plain dicts (the step returns the lazy :class:`StepInfos`)."""
        rec = StepRecord(self, elapsed, metrics is not None)
        return {a: AgentInfo(rec, i).copy() for i, a in enumerate(self.possible_agents)}

    def _with_coverage(self, out: dict) -> dict:
        """Add ``longest_gap``: the longest time any vertex went unvisited so far, counting the
        gaps still open now (a never-revisited vertex counts from its last visit)."""
        sim = self.sim
        worst = out.get("worst_idleness") or 0.0
        # now - min(last visit) is max(now - last visit) exactly (rounding is monotone)
        out["longest_gap"] = float(max(worst, sim.now - float(sim.last_visit.min())))
        return out

    def metrics(self) -> dict:
        """The live team metrics now (the full dict, nested entries included; ``infos`` hold
        its numeric entries), plus ``longest_gap``."""
        return self._with_coverage(self.sim.metrics())

    def state(self) -> np.ndarray:
        """The centralised state now (see :mod:`patrol_env.state`); needs an episode.  It is
        the full state whatever ``obs_knowledge`` says: a centralised critic may keep it while
        the actors read the honest observation."""
        if not hasattr(self.sim, "tracker"):
            raise RuntimeError("state() needs an episode: call reset() first")
        cfg = self.config
        return build_state(self.sim, cfg.world.duration, cfg.env.idleness_scale)

    def _reset_starts(self, value, draw: bool = True) -> tuple[int, ...] | None:
        """The start vertices of the next episode (option, config value or default); with
        ``draw`` False, random ones are checked but not drawn (None)."""
        n, m = self.config.world.n_robots, self.n_vertices
        if value is None:
            if self._default_starts is not None:
                return self._default_starts
            value = "random"
        if isinstance(value, str):
            if value != "random":
                raise ValueError(
                    f"reset option start_vertices={value!r}: must be 'random' or "
                    f"one vertex id per robot"
                )
            if n > m:
                raise ValueError(
                    f"reset option start_vertices='random': {n} robots cannot get "
                    f"distinct vertices of a map with {m}; give them explicitly"
                )
            if not draw:
                return None
            return tuple(int(v) for v in self.np_random.choice(m, n, replace=False))
        sv = _vertex_ids(value, "start_vertices", m)
        if len(sv) != n or any(not 0 <= v < m for v in sv):
            raise ValueError(
                f"reset option start_vertices={value!r}: must be {n} vertex ids in 0..{m - 1}"
            )
        return sv

    def _reset_anomalies(self, value) -> tuple[int, ...] | None:
        """The anomalies of the next episode from a reset option (None: drawn by the sim)."""
        m = self.n_vertices
        if value is None:
            return self._default_anomalies
        if isinstance(value, str):
            if value != "random":
                raise ValueError(
                    f"reset option anomalies={value!r}: must be 'random' or vertex ids"
                )
            count = self.config.world.anomalies.count
            if count > m:
                raise ValueError(f"n_anomalies = {count} > {m} vertices")
            return None
        an = tuple(sorted(_vertex_ids(value, "anomalies", m)))
        if len(set(an)) != len(an) or any(not 0 <= v < m for v in an):
            raise ValueError(
                f"reset option anomalies={value!r}: must be distinct vertex ids in 0..{m - 1}"
            )
        return an

    def summary(self) -> dict:
        """End-of-episode (or current) summary metrics, including per-robot detail, plus
        ``longest_gap`` (see :meth:`metrics`)."""
        return self._with_coverage(self.sim.summary())

    def record(self) -> dict:
        if not hasattr(self.sim, "tracker"):
            raise RuntimeError("record() needs an episode: call reset() first")
        return self._record()

    def _record(self) -> dict:
        """The episode's logs for plots (copies): ``series`` [(t, system error, robots in
        consensus)] and ``f_score`` [(t, F-score of the beliefs)] (both need
        ``record_series=True``), ``exchanges`` [(t, i, j)], ``routes``
        [(t, robot, vertex)] every vertex reached, passed vertices included (needs
        ``record_trajectories=True``), ``visits`` [(t, robot, vertex)] registered visits, plus
        ``start_vertices`` and ``anomalies``."""
        sim = self.sim
        return {
            "series": list(sim.tracker.series),
            "f_score": list(sim.tracker.f_series),
            "exchanges": list(sim.exchange_log),
            "routes": list(sim.route_log),
            "visits": list(sim.visit_log),
            "start_vertices": list(sim.start_vertices),
            "anomalies": list(sim.anomalies),
        }

    # ---- rendering ------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            return None
        from patrol_env.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.graph, self.config)
        img = self._renderer.draw(self.sim)
        if self.render_mode == "rgb_array":
            return img
        self._renderer.show()
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def make(
    map: str | PatrolGraph | object = "office",
    render_mode: str | None = None,
    info_metrics: str | None = None,
    api: str = "pettingzoo",
    **options,
) -> PatrolEnv:
    """Build the parallel env on ``map`` (built-in name, ``.graph`` path or graph object).

    ``options`` are :class:`~patrol_env.config.PatrolConfig` fields; a misspelt option raises
    ``TypeError`` naming it and an out-of-range value raises ``ValueError``.
    ``info_metrics`` ("step" or "end") says which infos carry the live team metrics (see the
    module docstring); it is not a config field because it does not change the episode.
    ``api="agilerl"`` returns the same env in AgileRL's convention (plain ``Box``
    observations, the mask and ``env_defined_actions`` in the infos:
    :mod:`patrol_env.integrations.agilerl`), whose ``info_metrics`` default is ``"end"``:
    AgileRL's vectorised env pickles every info of every step, so per-step team metrics
    halve its loop's speed (docs/env.md, "Infos and metrics"); the PettingZoo form's default
    is ``"step"`` (its infos are made when read, so they cost nothing unread).
    """
    if api not in APIS:
        raise ValueError(f"api={api!r}: must be one of {APIS}")
    if info_metrics is None:
        info_metrics = "end" if api == "agilerl" else "step"
    config = options.pop("config", None)
    graph = resolve_map(map)
    label = (
        map if isinstance(map, str) else (str(map) if hasattr(map, "__fspath__") else graph.name)
    )
    base = config if config is not None else PatrolConfig(map=str(label))
    if config is not None and "map" not in options and isinstance(map, str):
        options["map"] = map
    cfg = base.replace(**options)
    env = PatrolEnv(graph, cfg, render_mode=render_mode, info_metrics=info_metrics)
    if api == "agilerl":
        from patrol_env.integrations.agilerl import AgileRLParallelEnv

        return AgileRLParallelEnv(env)
    return env


def env(map: str | PatrolGraph | object = "office", render_mode: str | None = None, **options):
    """The AEC form of :func:`make` (:class:`patrol_env.aec.PatrolAECEnv`: PettingZoo's
    ``parallel_to_aec`` conversion, failed robots leaving after their last ``step(None)``)."""
    from patrol_env.aec import PatrolAECEnv

    return PatrolAECEnv(make(map, render_mode=render_mode, **options))
