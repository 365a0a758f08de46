"""Visits and measurements: the ``visiting`` part of PatrolSim (docs/metrics.md, docs/model.md).

A visit of robot i to vertex v at time t closes v's revisit interval (the idleness accumulators
of :class:`~patrol_env.sim.state.Visits`), is logged, and, unless the robot senses its next goal
at its decision (``sense_at="next_goal"``), is followed by the robot's measurement of v, which
updates its belief (``measurement_update``).  The part listens to ``arrived`` and ``passed`` (a
visit; every vertex reached goes into the route log with ``record_trajectories``) and to
``decided`` (``sense_at="next_goal"``: the measurement of the next goal).
"""

from __future__ import annotations

from patrol_env.sim.state import trim_log


class Visiting:
    """Registers visits and measurements in the episode's visits and beliefs (sim/state.py)."""

    def __init__(self, config, m: int, keep_logs: bool, log_window: int, routes: bool) -> None:
        """``routes``: every vertex reached goes into the route log (``record_trajectories``)."""
        self.m = m
        self._on_pass = config.perception.visit_on_pass
        self._routes = routes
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

    def handles(self) -> dict:
        return {}

    def listens(self) -> dict:
        """The signals it follows."""
        if self._routes:
            out = {"arrived": self.arrived, "passed": self.passed}
        else:  # the visit itself (no route log)
            out = {"arrived": self.visit, "passed": self.visit} if self._on_pass else {}
            out.setdefault("arrived", self.visit)
        if self._sense_next:
            out["decided"] = self.decided
        return out

    def start(self, events, world, visits, robots) -> None:
        """A new episode's state (sim/state.py)."""
        self.ev, self.world, self.vis, self.rob = events, world, visits, robots

    def arrived(self, i: int, v: int, t: float) -> None:
        """Robot i reaches its goal v: a visit."""
        if self._routes:
            self.vis.route_log.append((t, i, v))
        self.visit(i, v, t)

    def passed(self, i: int, v: int, t: float) -> None:
        """Robot i passes vertex v: a visit with ``visit_on_pass``."""
        if self._routes:
            self.vis.route_log.append((t, i, v))
        if self._on_pass:
            self.visit(i, v, t)

    def decided(self, i: int, goal: int, t: float) -> None:
        """``sense_at="next_goal"``: a robot measures its next goal when it takes it (not
        after an abandoned leg: the fork decides again without a reading)."""
        if not self.rob.abandoned[i]:
            self.measure(i, goal, t)

    def idle_advance(self, t: float) -> None:
        vis = self.vis
        dt = t - vis.t_idle
        if dt > 0.0:
            vis.idle_int += dt * (self.m * (t + vis.t_idle) * 0.5 - vis.slast)
            vis.t_idle = t

    def idleness_integral(self, t: float | None = None) -> float:
        """Integral over [0, t] of the summed instantaneous idleness of all vertices."""
        return self.vis.idleness_integral(self.ev.now if t is None else t)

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
