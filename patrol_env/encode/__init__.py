"""The observation encoder: one description of every observation layout and one writer.

Three arrays are made from the simulator's state at a step: the flat observation (one row per
robot, ``obs_mode="flat"``), the graph observation's node features (``obs_mode="graph"``) and
the centralised state (``env.state()``).  This package holds

* the layouts: :data:`FLAT_FIELDS` (the flat row's blocks, in order, each with its bounds and
  its writer), :data:`NODE_FIELDS` (the graph observation's node columns, likewise; their names
  are :data:`NODE_FEATURES` and :data:`VISIT_STAT_FEATURES`) and :class:`StateLayout`;
* :class:`Snapshot`: what the writers read, taken from B simulators of one shape (n robots,
  m vertices) at once, as arrays with a leading B;
* the writers :func:`write_flat`, :func:`write_nodes` and :func:`write_state`, which fill
  preallocated ``[B, n, ...]`` arrays (padded to V vertices) in a fixed number of whole-array
  numpy operations.

Modules: ``layout.py`` (the flat and node columns, their rules and writers, and
:data:`LAYOUT_VERSION`: a new column is one :class:`Field` entry there), ``snapshot.py``
(:class:`Snapshot`, :class:`Constants`, :func:`robot_edge`), ``leg_table.py`` (:class:`LegTable`:
the travelling robots' edges for B simulators in whole-array operations, kept by the batched
env across steps) and ``state_vector.py``
(:class:`StateLayout`, :func:`write_state`); this package re-exports their public names.

The parallel env (:mod:`patrol_env.env`) is B = 1 of these writers, the batched env
(:mod:`patrol_env.batch`) B episodes at once, the graph observation (:mod:`patrol_env.graph_obs`)
B = 1 of :func:`write_nodes`.  Every rule of the observations is written here once:

* a failed robot (``failures``, ``failure_rate``) reads like an absent one: it counts in no
  intention or position count (:func:`_counts` with ``Snapshot.alive``), its own row counts the
  working robots, and its state block is all zeros;
* a robot's own intention and position are not in its counts (:func:`_minus_own`);
* robots standing at a vertex are those not on a leg (``Snapshot.standing``);
* the honest observation (``obs_knowledge="channels"``): each robot's idleness, intention
  counts and (graph) robots present from what it knows (``Snapshot.known_idle``,
  ``known_goals``, ``known_present``, taken from the simulator's
  :mod:`~patrol_env.sim.knowledge`): a failed robot is then counted at the last goal heard
  from it, and a robot only where it is seen; ``obs_idleness="known"``: the idleness column
  alone from each robot's own table;
* the visit statistics (``obs_visit_stats``) from the broadcast visits.

:data:`LAYOUT_VERSION` names the flat and graph layouts; a saved model records it
(``agents.model_files``), so a model made for another layout is refused when loaded.
"""

from __future__ import annotations

from patrol_env.encode.layout import (
    FLAT_FIELDS,
    INTENTION_COL,
    LAYOUT_VERSION,
    NODE_FEATURES,
    NODE_FIELDS,
    VISIT_STAT_FEATURES,
    VISIT_STAT_FIELDS,
    Block,
    Field,
    FlatLayout,
    flat_layout,
    node_bounds,
    node_fields,
    patch_graph_intentions,
    write_flat,
    write_nodes,
)
from patrol_env.encode.snapshot import Constants, Snapshot, robot_edge
from patrol_env.encode.state_vector import StateLayout, build_state, state_space, write_state

__all__ = [
    "FLAT_FIELDS",
    "INTENTION_COL",
    "LAYOUT_VERSION",
    "NODE_FEATURES",
    "NODE_FIELDS",
    "VISIT_STAT_FEATURES",
    "VISIT_STAT_FIELDS",
    "Block",
    "Constants",
    "Field",
    "FlatLayout",
    "Snapshot",
    "StateLayout",
    "build_state",
    "flat_layout",
    "node_bounds",
    "node_fields",
    "patch_graph_intentions",
    "robot_edge",
    "state_space",
    "write_flat",
    "write_nodes",
    "write_state",
]
