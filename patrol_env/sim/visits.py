"""Visits and measurements: the ``visiting`` part of PatrolSim (docs/metrics.md, docs/model.md).

A visit of robot i to vertex v at time t closes v's revisit interval (the idleness accumulators
of :class:`~patrol_env.sim.state.Visits`), is logged, and, unless the robot senses its next goal
at its decision (``sense_at="next_goal"``), is followed by the robot's measurement of v, which
updates its belief (``measurement_update``).
"""

from __future__ import annotations

from patrol_env.sim.contacts import trim_log


class Visiting:
    """Registers visits and measurements in the episode's visits and beliefs (sim/state.py)."""

    def __init__(self, config, m: int, keep_logs: bool, log_window: int) -> None:
        self.m = m
        self._keep_logs, self.log_window = keep_logs, log_window
        self._sense_next = config.perception.sense_at == "next_goal"
        self._zero_until = (
            config.anomalies.appear_time
            if config.perception.reading_before_appear == "zero"
            else 0.0
        )
        # the reading replaces the belief (the fork's fusion with a decided reading does too)
        self._overwrite = (
            config.perception.measurement_update == "overwrite"
            or config.perception.fusion == "fork"
        )

    def start(self, events, world, visits) -> None:
        """A new episode's state (sim/state.py)."""
        self.ev, self.world, self.vis = events, world, visits

    def idle_advance(self, t: float) -> None:
        vis = self.vis
        dt = t - vis.t_idle
        if dt > 0.0:
            vis.idle_int += dt * (self.m * (t + vis.t_idle) * 0.5 - vis.slast)
            vis.t_idle = t

    def idleness_integral(self, t: float | None = None) -> float:
        """Integral over [0, t] of the summed instantaneous idleness of all vertices."""
        vis = self.vis
        t = self.ev.now if t is None else t
        dt = t - vis.t_idle
        return vis.idle_int + dt * (self.m * (t + vis.t_idle) * 0.5 - vis.slast)

    def visit(self, i: int, v: int, t: float) -> None:
        """Register a visit of robot i to vertex v at time t, and its measurement."""
        vis = self.vis
        dt = t - vis.t_idle  # _idle_advance(t), inlined
        if dt > 0.0:
            vis.idle_int += dt * (self.m * (t + vis.t_idle) * 0.5 - vis.slast)
            vis.t_idle = t
        last = vis.lastv[v]
        if vis.seen[v]:
            iv = t - last
            icnt, isum = vis.icnt, vis.isum
            c = icnt[v]
            if c:
                vis.mean_sum -= isum[v] / c
            else:
                vis.n_with += 1
            total = isum[v] + iv
            isum[v] = total
            icnt[v] = c + 1
            vis.mean_sum += total / (c + 1)
            vis.psum += iv
            vis.psq += iv * iv
            vis.nint += 1
            if iv > vis.worst:
                vis.worst = iv
        else:
            vis.seen[v] = True
        gain = t - last
        vis.visit_reward[i] += gain
        vis.slast += gain
        vis.last_visit[v] = t
        vis.lastv[v] = t
        vis.last_visit_by[i, v] = t
        vis.visit_count[v] += 1
        vis.visit_count_by[i, v] += 1
        log = vis.visit_log
        log.append((t, i, v))
        vis.n_visits += 1
        if len(log) > 2 * self.log_window and not self._keep_logs:
            vis.visit_base += trim_log(log, self.log_window)
        if not self._sense_next:
            self.measure(i, v, t)

    def measure(self, i: int, v: int, t: float) -> None:
        """Robot i measures vertex v at time t (``sense_at``) and updates its belief."""
        world = self.world
        if t < self._zero_until:  # the fork's service answers "no" until the appearance
            reading = 0
        else:
            reading = world.sensor.read(i, int(world.truth[v]), v)
        if reading:  # a 0 reading opens nothing in the detection tracker
            world.detection.reading(t, v, reading)
        beliefs = world.beliefs
        old = int(beliefs[i, v])
        code = 1 if reading else -1
        if self._overwrite:
            new = code
        else:  # perception.fuse(old, code), inlined
            s = old + code
            new = 1 if s > 1 else (-1 if s < -1 else s)
        if new != old:
            beliefs[i, v] = new
            world.tracker.changed_one(i, v, old, t)
