"""Long episodes keep only the latest visits/exchanges unless logs are asked for (same results)."""

from __future__ import annotations

import pytest

import baselines
import patrol_env
from patrol_env.sim import core


def test_window_keeps_counts_summaries_and_the_cursor_feed(monkeypatch):
    monkeypatch.setattr(core, "LOG_WINDOW", 40)
    runs = {}
    for keep in (False, True):
        env = patrol_env.make("office", n_robots=3, duration=2000.0, record_series=keep)
        pol = baselines.make("CBLS")  # reads view.visit_log_since every decision
        runs[keep] = (patrol_env.rollout(env, pol, seed=3), env.unwrapped.sim)
    (s_win, sim_win), (s_all, sim_all) = runs[False], runs[True]
    for s in (s_win, s_all):
        s.pop("wall_time")
    assert s_win == s_all
    window = sim_win.visiting.log_window
    assert window == max(40, 3 * sim_win.m + 3)
    assert sim_all.n_visits == len(sim_all.visit_log) > 2 * window  # the window was exceeded
    assert window <= len(sim_win.visit_log) <= 2 * window
    assert sim_win.n_visits == sim_all.n_visits
    assert sim_win.visit_log == sim_all.visit_log[sim_win.visit_base :]
    assert sim_win.exchange_log == sim_all.exchange_log[sim_win.exchange_base :]
    view = patrol_env.CoordinationView(sim_win)
    assert view.visit_log_since(sim_win.n_visits - 5) == sim_all.visit_log[-5:]
    with pytest.raises(ValueError, match="no longer kept"):
        view.visit_log_since(0)
