"""Event kinds of the simulator's heap, and the named signals its parts send each other.

Time is continuous.  Events sit in a heap of ``(time, kind, a, b, seq, version)``: at equal
times events are applied by kind, then by the robot ids ``a``, ``b``, and the
``itertools.count`` sequence makes the rest deterministic (SimPy's scheme).  Kinds, in the
order they are applied at equal times:

1. ``TRUTH``  the ground truth changes (an anomaly appears);
2. ``ARRIVE`` robot ``a`` reaches its goal: visit, measurement, the robot must decide;
3. ``PASS``   robot ``a`` passes vertex ``b`` on a multi-edge path (a visit if ``visit_on_pass``);
4. ``EXCH``   robots ``a < b`` exchange beliefs (equal-time exchanges: lower ``a``, then lower
   ``b`` first; with ``exchange_timers="robot"`` each robot whose own clock ran out
   initiates one, ``a`` first: :meth:`ContactSearch.exchange`);
5. ``INTF``   robot ``a`` (higher id) comes within ``interference_distance`` of robot ``b``
   (lower id): it pauses, stops (``"ros"``) or counts an interference (``"until_apart"``);
6. ``ABORT``  robot ``a`` abandons its leg (``interference_mode="ros"``, resends used up, or
   at rest after :meth:`LegPlanner.cancel`) and must decide again, no visit registered;
7. ``BLOCK``  robot ``a`` stops: robot ``b`` (lower id) is within ``blocking_clearance``;
8. ``UNBLOCK`` robot ``a`` goes on: ``b`` has been clear for ``blocking_resume_delay``;
9. ``APART``  robots ``a`` (higher id) and ``b`` are farther than ``interference_distance``
   again (``interference_mode="until_apart"``: :meth:`UntilApart.exit`).
10. ``RECOVER`` blocked robot ``a`` has run move_base's recovery behaviours: it aborts, backs up
   and resends its goal (``planner_recovery``; docs/model.md, "Meetings in narrow passages");
11. ``STALL`` robot ``a`` collides with robot ``b``, which it blocked: a stall is drawn;
12. ``FAIL``  robot ``a`` fails (``failures``, ``failure_rate``; :mod:`patrol_env.sim.failures`);
13. ``REVIVE`` failed robot ``a`` comes back (``failure_recovery_time``) and must decide.

The kinds are numbered in this order.  Each part of :class:`~patrol_env.sim.core.PatrolSim`
declares the kinds it handles (``handles()``: kind -> handler ``(a, b, t, version)``) and the
signals it listens to (``listens()``: signal name -> listener); the core builds its dispatch table
(:func:`dispatch_table`) and connects the listeners (:func:`connect_signals`) from these
declarations (docs/architecture.md, "Simulator").
"""

from __future__ import annotations

TRUTH, ARRIVE, PASS, EXCH, INTF, ABORT, BLOCK, UNBLOCK, APART, RECOVER, STALL, FAIL, REVIVE = range(
    13
)

#: the kinds' names, by number
KIND_NAMES = (
    "TRUTH ARRIVE PASS EXCH INTF ABORT BLOCK UNBLOCK APART RECOVER STALL FAIL REVIVE".split()
)


class SimError(RuntimeError):
    """Misuse of the simulator (deciding for a robot that is not at a decision point, ...)."""


class Signal:
    """One named signal: ``send(*args)`` calls its listeners in the order they were connected
    (bound to the listener itself when there is one, a no-op when there is none)."""

    __slots__ = ("name", "listeners", "send")

    def __init__(self, name: str) -> None:
        self.name = name
        self.listeners: list = []
        self.send = _nobody

    def connect(self, listener) -> None:
        """Call ``listener`` on every ``send``, after the listeners connected before it."""
        self.listeners.append(listener)
        if len(self.listeners) == 1:
            self.send = listener
        else:
            listeners = tuple(self.listeners)

            def send(*args) -> None:
                for fn in listeners:
                    fn(*args)

            self.send = send

    def __repr__(self) -> str:
        return f"Signal({self.name!r}, {len(self.listeners)} listeners)"


def _nobody(*args) -> None:
    """The ``send`` of a signal nobody listens to."""


class Signals:
    """The named signals of one simulator (the arguments each listener gets):

    - ``decided(i, goal, t)``: robot i, at a decision point, takes ``goal`` at t (sent before
      its leg is planned);
    - ``arrived(i, v, t)``: robot i reaches its goal v at t (its vertex is set);
    - ``passed(i, v, t)``: robot i passes vertex v of its route at t (its vertex is set);
    - ``replanned(i, t, reach, kind)``: robot i's plan changed at t: its pass events up to path
      length ``reach`` and its end event (``ARRIVE`` or ``ABORT``) are to be issued again;
    - ``cancelled(i, t)``: robot i's goal is cancelled at t (it brakes to rest);
    - ``failed(i, t)``: robot i fails at t (it has halted where it stood);
    - ``lanes_changed(closed)``: the single-lane edges with a halted robot inside changed
      (``closed``: edge -> halted robots); new routes go round them.
    """

    __slots__ = (
        "decided",
        "arrived",
        "passed",
        "replanned",
        "cancelled",
        "failed",
        "lanes_changed",
    )

    def __init__(self) -> None:
        self.decided = Signal("decided")
        self.arrived = Signal("arrived")
        self.passed = Signal("passed")
        self.replanned = Signal("replanned")
        self.cancelled = Signal("cancelled")
        self.failed = Signal("failed")
        self.lanes_changed = Signal("lanes_changed")

    def connect(self, name: str, listener) -> None:
        """Call ``listener`` whenever signal ``name`` is sent; a clear error for an unknown name."""
        if name not in self.__slots__:
            raise SimError(f"no signal {name!r}; the signals are {', '.join(self.__slots__)}")
        getattr(self, name).connect(listener)


def dispatch_table(parts) -> list:
    """The handler of each event kind (indexed by kind) from the parts' ``handles()``; a kind
    no part handles gets a handler raising :class:`SimError`, a kind two parts declare is a
    :class:`SimError` here."""
    table: list = [None] * len(KIND_NAMES)
    owner: list = [None] * len(KIND_NAMES)
    for part in parts:
        for kind, handler in part.handles().items():
            if table[kind] is not None:
                raise SimError(
                    f"two parts handle {KIND_NAMES[kind]} events: "
                    f"{type(owner[kind]).__name__} and {type(part).__name__}"
                )
            table[kind], owner[kind] = handler, part
    for kind, handler in enumerate(table):
        if handler is None:
            table[kind] = _unhandled(KIND_NAMES[kind])
    return table


def _unhandled(name: str):
    def handler(a: int, b: int, t: float, ver: int) -> None:
        raise SimError(f"a {name} event at t={t:.3f} ({a}, {b}): no part handles {name}")

    return handler


def connect_signals(parts, signals: Signals) -> None:
    """Connect every part's ``listens()`` to the signals, in the order of ``parts``."""
    for part in parts:
        for name, listener in part.listens().items():
            signals.connect(name, listener)
