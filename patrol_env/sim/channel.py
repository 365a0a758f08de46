"""Message loss and radio models (PatrolSim's ``channel``; docs/model.md, "Message loss and
radio models").

Two loss processes, each drawing from its own child stream of the episode generator:

* the **exchange channel**: every pairwise belief-exchange attempt (a pair in range with its
  timeout run out, ``sim/contacts.py``) is delivered or lost;
* the **message channel**: every coordination message a scripted policy sends on the reference
  agent-loop channel is delivered or lost per receiver, drawn when the policy asks the
  read-only view (``CoordinationView.delivered``).

A draw on a link at time t with sender-receiver distance d (metres):

* ``"bernoulli"``: one uniform u; delivered iff ``u < (1 - p) q(d)``, ``p`` the loss field
  (``message_loss`` / ``exchange_loss``).
* ``"gilbert_elliott"`` with ``(loss_good, loss_bad, good_to_bad, bad_to_good)`` (losses in
  [0, 1], switching rates per second): each link is a continuous-time two-state Markov chain.
  Its state at t is drawn exactly from the state at its previous draw t0 (``P(bad at t) =
  pi_b + (1[bad at t0] - pi_b) exp(-(a + b)(t - t0))``, ``pi_b = a / (a + b)``, a the
  good-to-bad and b the bad-to-good rate), at the link's first draw from the stationary law
  ``pi_b``: one uniform u1, bad iff ``u1 < P(bad)``.  Then one uniform u2: delivered iff
  ``u2 < (1 - loss_state) q(d)``.  Links: the unordered pair (i < j) for exchanges, the
  directed pair (sender, receiver) for messages.
* ``q(d)`` is the radio model ``comm_model``: ``"disc"``: 1 (exchanges happen only within
  ``comm_range``, messages reach every robot); ``"exponential"``: ``exp(-d / comm_decay_length)``
  (exchanges: d is the pair's distance at the attempt, at most ``comm_range``; messages: the
  distance between the two robots when the draw is made).

A process that is off (no loss and the disc model) has no stream and draws nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from patrol_env.sim.motion import position
from patrol_env.sim.streams import EXCHANGES, MESSAGES, child_stream

GOOD, BAD = 0, 1


class LossProcess:
    """One loss process over links (module docstring): its stream, per-link state, counters."""

    def __init__(self, rng, loss: float, ge, decay: float | None, keep: bool = False) -> None:
        self.rng = rng
        #: every draw ``(t, link, distance, delivered)`` when the episode keeps its logs
        #: (``record_series`` or ``record_trajectories``), else None
        self.log: list[tuple[float, tuple[int, int], float, bool]] | None = [] if keep else None
        self.loss = float(loss)
        self.ge = None if ge is None else tuple(float(x) for x in ge)
        self.decay = decay  # None: the disc model (q = 1)
        self.state: dict = {}  # link -> (state, time of its last draw)
        self.attempts = 0
        self.lost = 0
        if self.ge is not None:
            a, b = self.ge[2], self.ge[3]
            self._pi_bad = a / (a + b)
            self._rate = a + b

    def q(self, d: float) -> float:
        """The radio model's delivery probability at distance d."""
        return 1.0 if self.decay is None else math.exp(-d / self.decay)

    def p_bad(self, link, t: float) -> float:
        """P(link is in the bad state at t) given its last draw (stationary at the first)."""
        prev = self.state.get(link)
        if prev is None:
            return self._pi_bad
        s, t0 = prev
        if t < t0:
            raise ValueError(
                f"a Gilbert-Elliott link {link} was drawn at t={t0}, then asked at t={t}: "
                f"each link's draws must come in time order"
            )
        return self._pi_bad + (float(s == BAD) - self._pi_bad) * math.exp(-self._rate * (t - t0))

    def draw(self, link, t: float, d: float) -> bool:
        """Whether one transmission on ``link`` at t over distance d is delivered."""
        rng = self.rng
        if self.ge is None:
            loss = self.loss
        else:
            s = BAD if rng.random() < self.p_bad(link, t) else GOOD
            self.state[link] = (s, t)
            loss = self.ge[s]
        ok = rng.random() < (1.0 - loss) * self.q(d)
        self.attempts += 1
        if not ok:
            self.lost += 1
        if self.log is not None:
            self.log.append((t, link, d, ok))
        return ok


@dataclass(eq=False)
class ChannelState:
    """The loss processes of one episode (None: that loss is off, nothing is drawn)."""

    xchan: LossProcess | None = None  # the exchange channel
    mchan: LossProcess | None = None  # the message channel

    @property
    def exchanges_lost(self) -> int:
        return 0 if self.xchan is None else self.xchan.lost

    @property
    def messages_lost(self) -> int:
        return 0 if self.mchan is None else self.mchan.lost


class Channel:
    """The exchange and message channels of a simulator: set up from the config once, their
    :class:`ChannelState` made at each reset (:meth:`start`)."""

    def __init__(self, config, n: int, keep: bool = False) -> None:
        self.n = n
        comm = config.comm
        decay = comm.decay_length if comm.model == "exponential" else None
        self._decay = decay
        xl, ml = comm.exchange_loss, comm.message_loss  # sim/world_config.py LossModel
        ge_x = xl.gilbert_elliott if xl.kind != "bernoulli" else None
        ge_m = ml.gilbert_elliott if ml.kind != "bernoulli" else None
        self._exch_args = (xl.p, ge_x, decay)
        self._msg_args = (ml.p, ge_m, decay)
        lossy_x = xl.p > 0.0 or ge_x is not None or decay is not None
        # under message_channel="global" the messages are the exact broadcast (no draws)
        lossy_m = comm.message_channel == "agent_loop" and (
            ml.p > 0.0 or ge_m is not None or decay is not None
        )
        self._channels_on = (lossy_x, lossy_m)
        #: keep every draw (the episode records series or trajectories)
        self._keep = keep
        self.state = ChannelState()

    def start(self, rng, events, robots) -> None:
        """A new episode: make the loss streams, each its own named child of the episode
        generator (:mod:`patrol_env.sim.streams`), only for the losses that are on."""
        self.ev, self.rob = events, robots
        self.state = st = ChannelState()
        lossy_x, lossy_m = self._channels_on
        if lossy_x:
            st.xchan = LossProcess(child_stream(rng, EXCHANGES), *self._exch_args, keep=self._keep)
        if lossy_m:
            st.mchan = LossProcess(child_stream(rng, MESSAGES), *self._msg_args, keep=self._keep)

    @property
    def exchanges_lost(self) -> int:
        return self.state.exchanges_lost

    @property
    def messages_lost(self) -> int:
        return self.state.messages_lost

    @property
    def message_draws(self) -> int:
        """Coordination-message deliveries drawn so far (message x receiver)."""
        ch = self.state.mchan
        return 0 if ch is None else ch.attempts

    @property
    def exchange_draws(self) -> list | None:
        """The exchange channel's draws ``(t, (i, j), distance, delivered)`` (kept with
        ``record_series`` or ``record_trajectories``; None otherwise or when it is off)."""
        ch = self.state.xchan
        return None if ch is None else ch.log

    @property
    def message_draws_log(self) -> list | None:
        """The message channel's draws ``(t, (sender, receiver), distance, delivered)`` (as
        :attr:`exchange_draws`)."""
        ch = self.state.mchan
        return None if ch is None else ch.log

    def _distance(self, i: int, j: int) -> float:
        plan, now = self.rob.plan, self.ev.now
        (xi, yi), (xj, yj) = position(plan[i], now), position(plan[j], now)
        return math.hypot(xi - xj, yi - yj)

    def exchange_delivered(self, i: int, j: int, t: float) -> bool:
        """Draw one exchange attempt of pair (i, j) at t (now); True when no loss is on."""
        ch = self.state.xchan
        if ch is None:
            return True
        d = self._distance(i, j) if ch.decay is not None else 0.0
        return ch.draw((min(i, j), max(i, j)), t, d)

    def message_delivered(self, sender: int, receiver: int, t: float | None = None) -> bool:
        """Whether a coordination message sent by ``sender`` at t (its send time, default now)
        reaches ``receiver``; always True when the message channel has no loss.  The radio
        model's distance is the robots' distance now (the draw is made at the send)."""
        ch = self.state.mchan
        if ch is None:
            return True
        n = self.n
        if not (0 <= sender < n and 0 <= receiver < n and sender != receiver):
            raise ValueError(
                f"delivered({sender}, {receiver}): two different robot ids in 0..{n - 1}"
            )
        t = self.ev.now if t is None else float(t)
        d = self._distance(sender, receiver) if ch.decay is not None else 0.0
        return ch.draw((sender, receiver), t, d)
