"""The simulator core: plain numpy/python, no PettingZoo or Gymnasium, nothing of the env layer.

- :mod:`~patrol_env.sim.core`: :class:`PatrolSim`, its parts, the motion seam and the event loop;
- :mod:`~patrol_env.sim.events`: the event kinds, the named signals, the dispatch table;
- :mod:`~patrol_env.sim.state`: the shared episode state as dataclasses;
- :mod:`~patrol_env.sim.anomalies`: the ground truth over time (static, intermittent, dynamic);
- :mod:`~patrol_env.sim.legs`: routes, decisions, departure waits, rest points;
- :mod:`~patrol_env.sim.contacts`: exact pair contact search, interference pauses;
- :mod:`~patrol_env.sim.exchanges`: belief exchanges, their network and log;
- :mod:`~patrol_env.sim.visits`: visits and measurements;
- :mod:`~patrol_env.sim.blocking`: robots as obstacles, narrow passages, recovery, stalls;
- :mod:`~patrol_env.sim.halted`: blocks by a halted robot in a single-lane passage;
- :mod:`~patrol_env.sim.apart`: the 2014 interference count (``"until_apart"``);
- :mod:`~patrol_env.sim.failures`: robot failures and recoveries;
- :mod:`~patrol_env.sim.channel`: message and exchange loss, radio models;
- :mod:`~patrol_env.sim.motion`: travel times, turns, motion plans, closed-form first contact;
- :mod:`~patrol_env.sim.perception`: ternary beliefs, fusion, the noisy sensor;
- :mod:`~patrol_env.sim.metrics`: exact metric functions and incremental trackers;
- :mod:`~patrol_env.sim.readout`: live metrics and the end-of-episode summary;
- :mod:`~patrol_env.sim.placement`: default start vertices and anomaly placement.
"""

from __future__ import annotations

from patrol_env.sim.core import PatrolSim
from patrol_env.sim.events import SimError

__all__ = ["PatrolSim", "SimError"]
