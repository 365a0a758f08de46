"""Event kinds of the simulator's heap, in the order they are applied at equal times."""

from __future__ import annotations

TRUTH, ARRIVE, PASS, EXCH, INTF, ABORT, BLOCK, UNBLOCK, APART, RECOVER, STALL, FAIL, REVIVE = range(
    13
)


class SimError(RuntimeError):
    """Misuse of the simulator (deciding for a robot that is not at a decision point, ...)."""
