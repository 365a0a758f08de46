"""Belief exchanges between robot pairs (PatrolSim's ``exchanges``; docs/model.md).

A pair in range with its timer run out exchanges beliefs: ``exchange_timers="pair"``: one
exchange, the pair's timer restarts; ``"robot"`` (the fork's ``check_comparison_range``,
src/PatrolAgent.cpp:1007-1037): each robot whose own clock for the other has run
``comm_timeout`` initiates one exchange (lower id first) and restarts only its own clock; both
robots end with the fused vector either way.  With exchange loss (:mod:`~patrol_env.sim.channel`)
each attempt is drawn first: a lost one fuses nothing and is not counted as an exchange, but
restarts the timer as an exchange would (the next attempt is ``comm_timeout`` later).

Every motion backend finds the contacts its own way (the closed-form pair search of
:mod:`~patrol_env.sim.contacts`, or the bodies' positions) and calls :meth:`Exchanges.exchange`.
"""

from __future__ import annotations

from patrol_env.sim.perception import fuse_vectors, fuse_vectors_fork
from patrol_env.sim.state import trim_log


class Exchanges:
    """The exchanges of beliefs, their network and log (sim/state.py ``Pairs``), through the
    exchange channel's loss (the one part it calls)."""

    def __init__(self, config, channel, keep_logs: bool, log_window: int) -> None:
        self.cfg = config
        self.channel = channel
        self.one_sided = config.comm.exchange_timers == "robot"  # the fork's per-robot clocks
        self._fuse_vec = fuse_vectors_fork if config.perception.fusion == "fork" else fuse_vectors
        # the exchange log (see trim_log): complete with record_series / record_trajectories
        self._keep_logs, self._log_window = keep_logs, log_window

    def start(self, world, pairs) -> None:
        """A new episode's state (sim/state.py)."""
        self.world, self.pairs = world, pairs

    def exchange(self, i: int, j: int, t: float) -> None:
        """Pair i < j is in range at t with a timer run out: the attempts (module docstring)."""
        le = self.pairs.last_exchange
        if self.one_sided:
            to = self.cfg.comm.timeout
            for a, b in ((i, j), (j, i)):
                if le[a][b] + to <= t:
                    if self.channel.exchange_delivered(a, b, t):  # sim/channel.py: a lost attempt
                        self._exchange_once(a, b, t)  # fuses nothing, restarts the clock
                    le[a][b] = t
        else:
            if self.channel.exchange_delivered(i, j, t):
                self._exchange_once(i, j, t)
            le[i][j] = t

    def _exchange_once(self, a: int, b: int, t: float) -> None:
        """Robot a initiates an exchange with robot b: both get ``fusion(b_a, b_b)``."""
        pairs = self.pairs
        bel = self.world.beliefs
        if bel[a].tobytes() != bel[b].tobytes():  # the same int8 rows: equal bytes, equal values
            oa, ob = bel[a].copy(), bel[b].copy()
            fused = self._fuse_vec(oa, ob)
            bel[a] = fused
            bel[b] = fused
            i, j = min(a, b), max(a, b)  # the tracker is told in id order (as before)
            self.world.tracker.changed(i, oa if i == a else ob, t)
            self.world.tracker.changed(j, ob if j == b else oa, t)
        i, j = (a, b) if a < b else (b, a)
        w = pairs.W
        c = int(w[i, j]) + 1
        w[i, j] = c
        w[j, i] = c
        pairs.ac_cache = None
        if c == 1:  # a new pair: the 0/1 network changed
            pairs.acb_cache = None
        ri, rj = self._find(i), self._find(j)
        if ri != rj:
            pairs.comp[max(ri, rj)] = min(ri, rj)
            pairs.n_comp -= 1
        pairs.exchange_log.append((t, i, j))
        pairs.n_exchanges += 1
        if not self._keep_logs and len(pairs.exchange_log) > 2 * self._log_window:
            pairs.exchange_base += trim_log(pairs.exchange_log, self._log_window)

    def _find(self, i: int) -> int:
        comp = self.pairs.comp
        while comp[i] != i:
            comp[i] = comp[comp[i]]
            i = comp[i]
        return i
