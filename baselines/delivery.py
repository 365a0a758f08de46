"""Message delivery as the reference's robots see it (``delivery="tables"``; docs/baselines.md, As the reference code runs them).

In ROS patrolling_sim a robot's algorithm state changes only when a message reaches it, and
only when its main loop polls: ``PatrolAgent::run`` (PatrolAgent.cpp:359-397) ticks at
``ros::Rate loop_rate(30)`` and calls ``processEvents`` at every tick except the one that
handles its own goal (``onGoalComplete``).  The subscriber callback (``resultsCB``,
PatrolAgent.cpp:931, then the algorithm's ``receive_results``, e.g. GBS_Agent.cpp:158-173)
only stores the message's fields and sets ONE flag (``arrived``, ``intention``), so of several
messages received between two polls only the last is applied (GBS_Agent.cpp:118-136,
SEBS_Agent.cpp:138-164, CBLS_Agent.cpp:217-246), and the idleness table records the visit at
the poll instant (``last_visit[v] = now``), not at the visit.

The model here, exact and deterministic (no time sampling), computed from the send times:

* A message sent with robot j's decision at t is delivered at ``t + message_delay * k`` for
  its k-th message of that decision (``do_send_message`` sleeps before publishing,
  PatrolAgent.cpp:893-905).  A robot ignores its own messages.
* Robot k's loop restarts after each of its own decisions: the decision at t blocks for its
  own sends, ``busy = message_delay * (messages sent)``, and ``ros::Rate`` then resets its
  cycle (the overrun exceeds a period), so k's polls are at ``t + busy + j P``, j = 0, 1, ...,
  up to (not including) its next decision, ``P = poll_period = 1/30`` s.  Before its first
  decision (t = 0 for every robot) there are no polls.
* A message delivered at d is applied at the first poll at or after d; if that poll would be
  at or after k's next decision, at the first poll after that decision (the goal-handling
  tick does not poll).  Of the messages of one poll, only the last delivered is applied (ties:
  the order they were sent in); the others are lost (``lost`` counts them).

* With message loss (docs/model.md, "Message loss and radio models") each message is drawn
  per receiver when it is sent (``view.delivered(sender, receiver, t)`` for the receivers in
  id order; the Mailbox's ``delivered``): a receiver that loses it never sees it (it is not
  applied and overwrites nothing).  ``dropped`` counts those (message, receiver) pairs.

Not modelled: the goal-handling tick is the sim's arrival instant (the reference notices the
arrival at its next tick, up to 1/30 s later); ticks missed while the robot sleeps its 0.5 s
interference stop (PatrolAgent.cpp:760) still poll.
"""

from __future__ import annotations

import math
from typing import Any

#: the reference's main-loop rate: ``ros::Rate loop_rate(30)`` (PatrolAgent.cpp:359)
POLL_PERIOD = 1.0 / 30.0


def _comm(config) -> Any:
    """The communication sub-config of ``config``: a world config (the coordination view's
    ``world``) or a flat PatrolConfig (its ``world``); None for None."""
    return getattr(getattr(config, "world", config), "comm", None)


def reference_agent_loop(config) -> bool:
    """Whether ``config`` (the view's world config, or a PatrolConfig) sends the coordination
    messages through the reference agent's loop (``message_channel="agent_loop"``: per-robot
    tables, polled by ``PatrolAgent::run``, PatrolAgent.cpp:359-397).  The policies' message
    delivery and DTAP's auction waits follow this field, never the preset's name
    (docs/baselines.md "Mechanisms, not preset names")."""
    comm = _comm(config)
    return comm is not None and comm.message_channel == "agent_loop"


def lossy_messages(config) -> bool:
    """Whether ``config`` loses coordination messages on the agent-loop channel (a Bernoulli
    ``message_loss``, the Gilbert-Elliott model, or a distance-dependent ``comm_model``)."""
    if not reference_agent_loop(config):
        return False
    comm = _comm(config)
    return not comm.message_loss.lossless or comm.model != "disc"


def resolve_delivery(delivery: str | None, config) -> str:
    """``delivery`` as given ("global" or "tables"), or None: "tables" when ``config`` models the
    reference agent's loop (:func:`reference_agent_loop`: every preset but ``graph``, or
    ``message_channel="agent_loop"`` set by hand), else "global".  "global" (the exact
    instantaneous channel) is refused when the config loses messages (:func:`lossy_messages`):
    the loss is drawn per message on the tables' timeline."""
    if delivery is None:
        return "tables" if reference_agent_loop(config) else "global"
    if delivery not in ("global", "tables"):
        raise ValueError(f"delivery must be 'global', 'tables' or None, got {delivery!r}")
    if delivery == "global" and lossy_messages(config):
        raise ValueError(
            "delivery='global' is the exact instantaneous channel, but the config loses "
            "coordination messages (message_loss, message_loss_model or comm_model): use "
            "delivery='tables' or None"
        )
    return delivery


class Mailbox:
    """The broadcast messages of one team and each robot's polls (module docstring)."""

    def __init__(
        self,
        n: int,
        message_delay: float,
        poll_period: float = POLL_PERIOD,
        delivered=None,
    ) -> None:
        if not (isinstance(poll_period, (int, float)) and 0.0 < poll_period < math.inf):
            raise ValueError(
                f"poll_period must be a positive number of seconds, got {poll_period!r}"
            )
        self.n = n
        self.delay = float(message_delay)
        self.period = float(poll_period)
        self.log: list[tuple[float, int, int, Any]] = []  # (delivery, seq, sender, payload)
        self._seq = 0
        self.cursor = [0] * n  # log entries robot k has dealt with
        self.base: list[float | None] = [None] * n  # k's first poll after its last decision
        self.lost = 0  # messages overwritten before a poll applied them
        self.applied = 0
        # message loss: ``delivered(sender, receiver, t)`` (the view's draw), None = lossless
        self.delivered = delivered
        self.dropped = 0  # (message, receiver) pairs lost on the channel
        self._drops: dict[int, frozenset[int]] = {}  # seq -> receivers that lost it

    def send(self, t: float, sender: int, payload: Any, k: int = 1) -> None:
        """Robot ``sender``'s k-th message of its decision at t (delivered after k delays)."""
        entry = (t + self.delay * k, self._seq, sender, payload)
        if self.log and entry[0] < self.log[-1][0]:
            raise ValueError(
                f"robot_{sender}'s message at t={t} would be delivered before "
                f"one sent earlier: messages must be sent in delivery order"
            )
        if self.delivered is not None:
            lost = frozenset(
                r for r in range(self.n) if r != sender and not self.delivered(sender, r, t)
            )
            if lost:
                self._drops[self._seq] = lost
                self.dropped += len(lost)
        self._seq += 1
        self.log.append(entry)

    def poll_time(self, k: int, d: float) -> float | None:
        """The poll of robot k's current schedule that applies a message delivered at d."""
        base = self.base[k]
        if base is None:
            return None
        if d <= base:
            return base
        return base + math.ceil((d - base) / self.period - 1e-9) * self.period

    def collect(self, k: int, t: float) -> list[tuple[float, int, Any]]:
        """The messages robot k applies before its decision at t: ``(poll time, sender,
        payload)``, one per poll, in poll order (the last delivered of each poll)."""
        out: list[tuple[float, int, Any]] = []
        log, c = self.log, self.cursor[k]
        while c < len(log):
            d, seq, s, payload = log[c]
            if s != k and not (self._drops and k in self._drops.get(seq, ())):
                p = self.poll_time(k, d)
                if p is None or p >= t:
                    break
                if out and out[-1][0] == p:
                    out[-1] = (p, s, payload)
                    self.lost += 1
                else:
                    out.append((p, s, payload))
                    self.applied += 1
            c += 1
        self.cursor[k] = c
        return out

    def restart(self, k: int, t: float, busy: float) -> None:
        """Robot k decided at t and was blocked ``busy`` seconds by its own sends."""
        self.base[k] = t + busy
