"""The graph observation (``obs_mode="graph"``): per-vertex features, edge lengths, a validity
mask and the robot's index, padded to ``max_vertices`` so one policy fits maps of several sizes.

For robot i at time t, with V = ``max_vertices`` (default m) and rows m..V-1 all zero:

==============  ===========  ==================================================================
key             shape        content
==============  ===========  ==================================================================
``nodes``       (V, 6)       per vertex v: [0] shared idleness ``t - last_visit(v)`` /
                             ``idleness_scale`` (what the broadcast channel tells every robot);
                             [1] robot i's belief code (-1 = 0, 0 = 1/2, +1 = 1); [2] number of
                             OTHER robots standing at v (not travelling); [3] number of OTHER
                             robots whose goal (announced intention) is v; [4] 1 at robot i's
                             vertex; [5] 1 at robot i's goal (= its vertex while deciding);
                             with ``obs_visit_stats=True`` (V, 8): [6] the mean of v's
                             completed revisit intervals so far / ``idleness_scale`` (0 before
                             its first), [7] ``1 / (c_v + 1)`` for its c_v completed intervals
                             (both from the broadcast visits, like [0])
``edges``       (V, V)       edge length / (``speed`` * ``idleness_scale``): the cruise-speed
                             travel time of the edge in idleness units; 0 = no edge (symmetric,
                             zero diagonal, constant over an episode)
``node_mask``   (V,) int8    1 for the map's m vertices, 0 for padding
``robot``       (2,)         (robot index i, team size n)
``time``        (1,)         t / ``duration``
==============  ===========  ==================================================================

The space depends only on V (robot counts are bounded by +inf, not n - 1), so envs with
different maps and team sizes but one ``max_vertices`` share it (:func:`graph_observation_space`).
A ``Dict`` of ``Box`` spaces: SB3 (``MultiInputPolicy`` or a custom features extractor) and
TorchRL accept it as it is.  The padding (a fixed V with a mask, rather than variable-size
graphs) keeps every training batch of several maps a dense tensor; the action space is
``Discrete(V)`` and the action mask is 0 on padding rows.  Padding is a batching device, not
part of a policy: a policy whose weights do not depend on V (``agents.graph_policy``) runs on
any padding, and a saved one is re-padded to the env's V when it is bound to an env
(``agents.policy.fit_graph_policy``), so ``max_vertices=None`` (each map its own m) is the
right choice outside training.  Built straightforwardly per robot.

Column [0] is the team-wide idleness by default (``obs_idleness="shared"``): the simulator's last
visit of each vertex, which every robot knows at once whatever the message channel loses.  With
``obs_idleness="known"`` robot i reads ``t - known_i(v)`` instead, from its own table: it starts
as the last visits at reset (the start vertices), robot i's own visits enter it at once, and a
visit of another robot enters it when the message channel delivers that visit's message to i
(``sim.message_delivered(sender, i, t)`` at the visit time t; one draw per visit and receiver,
visits in the order the simulator registered them, receivers in id order, failed receivers
skipped).  The tables are brought up to date whenever an observation is built, so under a
distance-dependent radio model the distance is the robots' distance at that update.  Messages
arrive without delay; the other columns ([2] positions, [3] intentions, and the visit
statistics) stay team-wide.

A failed robot (``failures``, ``failure_rate``) reads like an absent one: it is in no other
robot's counts [2] and [3] (its own observation, the last it gets, counts the working robots).

With ``obs_knowledge="channels"`` (the honest observation, :mod:`patrol_env.sim.knowledge`)
the team columns are robot i's own: [0] from its own table (as ``"known"``, with the message
delay of ``message_channel="agent_loop"``), [3] the goals it heard (a failed robot stays at
the last one), [2] the robots it sees within ``comm_range``.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from patrol_env.encode import (
    INTENTION_COL,
    NODE_FEATURES,
    VISIT_STAT_FEATURES,
    Constants,
    Snapshot,
    node_bounds,
    patch_graph_intentions,
    write_nodes,
)

__all__ = [
    "INTENTION_COL",
    "NODE_FEATURES",
    "VISIT_STAT_FEATURES",
    "GraphObservation",
    "graph_observation_space",
    "patch_graph_intentions",
]


def graph_observation_space(n_vertices: int, visit_stats: bool = False) -> spaces.Dict:
    """The graph observation space padded to ``n_vertices`` rows (with or without the
    ``obs_visit_stats`` columns): the only thing in it that depends on the map is the padding,
    so a policy that fits one padding fits any other (``agents.policy.fit_graph_policy``)."""
    V = int(n_vertices)
    low, high = node_bounds(V, visit_stats)
    inf = np.inf
    return spaces.Dict(
        {
            "nodes": spaces.Box(low, high, dtype=np.float32),
            "edges": spaces.Box(0.0, inf, (V, V), dtype=np.float32),
            "node_mask": spaces.Box(0, 1, (V,), dtype=np.int8),
            "robot": spaces.Box(0.0, inf, (2,), dtype=np.float32),
            "time": spaces.Box(0.0, 1.0, (1,), dtype=np.float32),
        }
    )


class GraphObservation:
    """Builds graph observations of one env (its graph and config are fixed)."""

    def __init__(self, graph, config) -> None:
        world, obs = config.world, config.env.observation
        m, n = graph.n_vertices, world.n_robots
        V = obs.max_vertices or m
        self.m, self.n, self.V = m, n, V
        self.scale = float(config.env.idleness_scale)
        self.duration = float(world.duration)
        self.consts = Constants([self.scale], [self.duration])
        self.visit_stats = bool(obs.visit_stats)
        self.features = NODE_FEATURES + (VISIT_STAT_FEATURES if self.visit_stats else ())
        edges = np.zeros((V, V), dtype=np.float32)
        cost = np.asarray(graph.cost, dtype=np.float64)
        for v, nb in enumerate(graph.neighbors):
            for u in nb:
                edges[v, u] = cost[v, u] / (world.motion.speed * self.scale)
        mask = np.zeros(V, dtype=np.int8)
        mask[:m] = 1
        edges.flags.writeable = False
        mask.flags.writeable = False
        self.edges, self.node_mask = edges, mask
        self.space = graph_observation_space(V, self.visit_stats)

    def snapshot(self, sim) -> Snapshot:
        """The encoder's snapshot of ``sim`` now, with what these observations read."""
        return Snapshot.take(
            [sim],
            self.consts,
            motion=True,
            knowledge=True,
            sight=True,
            visit_stats=self.visit_stats,
        )

    def observe(self, sim, i: int) -> dict[str, np.ndarray]:
        """Robot i's observation (all fresh arrays: callers may keep or modify them)."""
        return self.observe_all(sim)[i]

    def observe_all(self, sim) -> list[dict[str, np.ndarray]]:
        """Every robot's observation, in id order (the node features of all robots written
        at once by :func:`patrol_env.encode.write_nodes`; each robot's arrays its own)."""
        nodes = np.zeros((1, self.n, self.V, len(self.features)), dtype=np.float32)
        write_nodes(nodes, self.snapshot(sim))
        t = sim.now / self.duration
        return [
            {
                "nodes": nodes[0, i],
                "edges": self.edges.copy(),
                "node_mask": self.node_mask.copy(),
                "robot": np.array([i, self.n], dtype=np.float32),
                "time": np.array([t], dtype=np.float32),
            }
            for i in range(self.n)
        ]
