"""The read-only coordination view (docs/model.md, Coordination channel): what the global broadcast channel carries.

The classic patrol algorithms coordinate over an instantaneous, global channel (visits,
intentions).  Scripted policies may read exactly this view plus their own memory; they never see
the ground truth or another robot's beliefs, and they act only through ``env.step``.  The one
perception accessor, ``own_belief(i)``, is for the robot a policy is deciding for: robot i's own
belief vector (what its sensor and its exchanges told it), never another robot's.  Every array
returned here is a read-only view of the simulator's live state (it changes as the episode runs;
copy it to keep a snapshot).

=====================  ==========================================================================
``time``               current simulated time (s)
``world``              the world config the simulator runs (``world.comm.message_delay``, ...);
                       ``config`` is the env's flat config as the user wrote it
``n_robots``           team size n
``graph``              the :class:`~patrol_env.maps.PatrolGraph`: ``pos``, ``neighbors``, ``cost``
                       (metres), ``dist`` / ``hops`` / ``next_hop`` (all-pairs shortest paths),
                       ``units_per_metre`` (native cost units, e.g. pixels of a ``.graph`` map)
``deciding``           tuple of robots that must choose a goal now
``vertex``             (n,) last vertex each robot reached (its current vertex when at one)
``prev_vertex``        (n,) the vertex reached before ``vertex`` (-1 before the first move)
``goal``               (n,) each robot's current goal: its announced intention (equal to
                       ``vertex`` while deciding)
``start_vertex``       (n,) start vertices
``initial_pose``       (n,) each robot's initial (x, y) in metres: its patrolling_sim
                       ``initial_poses.txt`` pose where it was placed by one, else the position
                       of its start vertex (DTAG's distance from origin)
``start_wait``         (n,) each robot's start jitter: the wait before its first departure
                       (s), drawn at reset (``start_jitter``)
``position(i)``        robot i's (x, y) in metres now
``moving(i)``          whether robot i is travelling now
``last_visit``         (m,) time of the latest registered visit of each vertex by any robot
                       (0.0 when never visited: idleness counts from t = 0)
``last_visit_by``      (n, m) the same per robot (0.0 when never visited by that robot)
``visit_count``        (m,) registered visits per vertex (start vertices count 1 at t = 0)
``visit_count_by``     (n, m) the same per robot
``visit_log``          tuple of the registered visits ``(time, robot, vertex)`` in time order:
                       every visit with ``record_series`` or ``record_trajectories``, else the
                       latest ones (at least ``sim.core.LOG_WINDOW``, and more than one step
                       adds; long episodes run in flat memory)
``visit_log_since(k)`` the visits with episode index >= k (a cursor feed: read every step, it
                       never misses one); ``n_visits`` the number of visits so far
``idleness()``         (m,) ``time - last_visit`` (shared idleness)
``own_idleness(i)``    (m,) ``time - last_visit_by[i]`` (robot i's own idleness)
``own_belief(i)``      (m,) int8 robot i's OWN ternary belief codes (-1 = 0, 0 = 1/2, +1 = 1);
                       call it only for the robot being decided (tests guard this)
``leg_abandoned(i)``   whether deciding robot i gave up its last leg (``interference_mode="ros"``,
                       or a ``cancel``)
=====================  ==========================================================================

The one thing a policy may *do* through the view is declare the coordination messages it
sends: ``send(i, count=1)`` while robot i is deciding records ``count`` messages with its
pending decision, and the robot's departure then waits ``message_delay`` per message (the
reference blocks before each message it sends, ``PatrolAgent::do_send_message``).  Scripted
policies declare a per-decision count with ``ScriptedPolicy.messages_per_decision``.
``wait(i, seconds)`` adds a plain extra wait to robot i's pending departure (the policy's own
processing time: DTAP's auction rounds under ``fidelity="ros"``); both are reset at departure.
``delivered(sender, receiver, t=None)`` is the message channel's draw (docs/model.md, "Message
loss and radio models"): whether the coordination message ``sender`` sends at t (default now,
never later than now) reaches ``receiver``.  Always True without message loss; with it, each
call draws once from the channel's own stream (so call it once per message and receiver, at
send time, in a fixed order); ``message_loss_on`` says whether it can be False.
``cancel(i)`` stops a *travelling* robot i (not deciding, goal not reached; else an error): it
brakes at ``accel`` to rest (``v^2 / (2 accel)`` of path), registers no visit and decides again
from its rest point with ``leg_abandoned(i)`` true (``PatrolSim.cancel``; DTAG's re-target).
A cancel of a failed robot (robot failures, docs/model.md "Robot failures") is lost: nothing
happens, as a request sent to a robot whose software is down; the view tells no policy who
has failed (its ``deciding`` simply never lists a failed robot).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from patrol_env.sim.core import PatrolSim


def _initial_poses(graph, starts) -> tuple[tuple[float, float], ...]:
    """See :attr:`CoordinationView.initial_pose`."""
    from patrol_env.maps import MapError, nearest_vertex, read_initial_poses
    from patrol_env.sim.placement import poses_file_for

    pos = [(float(graph.pos[s][0]), float(graph.pos[s][1])) for s in starts]
    path = poses_file_for(graph)
    if path is None:
        return tuple(pos)
    try:
        poses = read_initial_poses(path, f"{graph.name}_{len(starts)}")
    except MapError:
        return tuple(pos)
    if len(poses) != len(starts):
        return tuple(pos)
    return tuple(
        (float(p[0]), float(p[1])) if nearest_vertex(graph, p) == int(s) else q
        for p, s, q in zip(poses, starts, pos, strict=True)
    )


def _ro(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


class CoordinationView:
    """Read-only window on a :class:`~patrol_env.sim.core.PatrolSim` (see the module docstring)."""

    def __init__(self, sim: PatrolSim, config: Any = None) -> None:
        self._sim = sim
        self._config = config
        self._poses: tuple[tuple, tuple[tuple[float, float], ...]] | None = None

    @property
    def time(self) -> float:
        return self._sim.now

    @property
    def n_robots(self) -> int:
        return self._sim.n

    @property
    def n_vertices(self) -> int:
        return self._sim.m

    @property
    def graph(self):
        return self._sim.graph

    @property
    def config(self):
        """The env's flat :class:`~patrol_env.config.PatrolConfig` as the user wrote it, for
        printing and saving (the simulator's :class:`~patrol_env.sim.world_config.WorldConfig`
        when the view was made without it); policies read :attr:`world`."""
        return self._config if self._config is not None else self._sim.cfg

    @property
    def world(self):
        """The :class:`~patrol_env.sim.world_config.WorldConfig` the simulator runs (e.g.
        ``world.comm.message_channel``, ``world.comm.message_delay``), with or without a flat
        config."""
        return self._sim.cfg

    @property
    def deciding(self) -> tuple[int, ...]:
        return tuple(self._sim.pending)

    @property
    def vertex(self) -> tuple[int, ...]:
        return tuple(self._sim.vertex)

    @property
    def prev_vertex(self) -> tuple[int, ...]:
        return tuple(self._sim.prev)

    @property
    def goal(self) -> tuple[int, ...]:
        return tuple(self._sim.goal)

    @property
    def start_vertex(self) -> tuple[int, ...]:
        return self._sim.start_vertices

    @property
    def start_wait(self) -> tuple[float, ...]:
        """Robot i's start jitter (s): its first departure waits this long (docs/model.md,
        "Start jitter"); the reference's agents take their first decision then."""
        return tuple(self._sim.start_wait)

    @property
    def initial_pose(self) -> tuple[tuple[float, float], ...]:
        """Robot i's initial (x, y): the map's ``initial_poses.txt`` entry ``<map>_<n>`` pose i
        when the map has one for this team size and robot i's start vertex is that pose's
        nearest vertex (the default placement, or the same vertices given explicitly), else
        the position of robot i's start vertex.  Read once per set of start vertices."""
        key = (id(self._sim.graph), tuple(self._sim.start_vertices))
        if self._poses is None or self._poses[0] != key:
            self._poses = (key, _initial_poses(self._sim.graph, self._sim.start_vertices))
        return self._poses[1]

    def position(self, i: int) -> tuple[float, float]:
        return self._sim.position(i)

    def moving(self, i: int) -> bool:
        return self._sim.moving(i)

    @property
    def last_visit(self) -> np.ndarray:
        return _ro(self._sim.last_visit)

    @property
    def last_visit_by(self) -> np.ndarray:
        return _ro(self._sim.last_visit_by)

    @property
    def visit_count(self) -> np.ndarray:
        return _ro(self._sim.visit_count)

    @property
    def visit_count_by(self) -> np.ndarray:
        return _ro(self._sim.visit_count_by)

    @property
    def visit_log(self) -> tuple[tuple[float, int, int], ...]:
        """A copy of the kept log (O(length)); prefer :meth:`visit_log_since` in a loop.  All
        visits with ``record_series``/``record_trajectories``, else the latest ones."""
        return tuple(self._sim.visit_log)

    @property
    def n_visits(self) -> int:
        """Number of registered visits so far (episode indices run 0 .. n_visits - 1)."""
        return self._sim.n_visits

    def visit_log_since(self, k: int) -> list[tuple[float, int, int]]:
        """The visits with episode index >= k, in time order (a copy of just those entries).

        Raises ``ValueError`` if visit k is no longer kept (only the latest visits are kept
        without ``record_series``/``record_trajectories``; reading every step never hits it)."""
        sim = self._sim
        base = sim.visit_base
        if k < base:
            raise ValueError(
                f"visit_log_since({k}): visits before index {base} are no longer "
                f"kept (read the feed every step, or make the env with "
                f"record_series=True to keep the whole log)"
            )
        return sim.visit_log[k - base :]

    def idleness(self) -> np.ndarray:
        return self._sim.now - self._sim.last_visit

    def own_idleness(self, i: int) -> np.ndarray:
        return self._sim.now - self._sim.last_visit_by[i]

    def own_belief(self, i: int) -> np.ndarray:
        """Robot i's own belief vector (read-only live view of its row; codes of docs/model.md, Perception)."""
        return _ro(self._sim.beliefs[i])

    def leg_abandoned(self, i: int) -> bool:
        """Whether robot i decides because it abandoned its leg (no goal reached)."""
        return self._sim.abandoned[i]

    @property
    def message_loss_on(self) -> bool:
        """Whether the message channel can lose messages (:meth:`delivered` may be False)."""
        return self._sim.channel.state.mchan is not None

    def delivered(self, sender: int, receiver: int, t: float | None = None) -> bool:
        """Whether the message ``sender`` sends at t (default now) reaches ``receiver`` (a draw
        of the message channel; see the module docstring)."""
        return self._sim.message_delivered(sender, receiver, t)

    def cancel(self, i: int) -> None:
        """Travelling robot i cancels its goal: brakes to rest, then decides again (see above)."""
        self._sim.cancel(i)

    def send(self, i: int, count: int = 1) -> None:
        """Robot i (deciding) sends ``count`` messages with its pending decision (see above)."""
        self._sim.send(i, count)

    def wait(self, i: int, seconds: float) -> None:
        """Robot i (deciding) waits ``seconds`` (>= 0) more before departing (see above)."""
        self._sim.wait(i, seconds)
