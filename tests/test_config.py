"""The frozen, validated, serialisable config (one object per run)."""

from __future__ import annotations

import dataclasses

import pytest

from patrol_env.config import PatrolConfig


def test_defaults_are_the_reference_study_setting():
    """Defaults mirror docs/model.md: 5 m range, 30 s timeout, 3600 s, v=1, a=0.5, 0.2 s per message,
    no plain decision delay, 1 s start jitter, q=7/8; fidelity "graph"."""
    c = PatrolConfig()
    assert (
        c.comm_range,
        c.comm_timeout,
        c.duration,
        c.speed,
        c.accel,
        c.message_delay,
        c.decision_delay,
        c.start_jitter,
        c.turn_rate,
        c.visit_on_pass,
    ) == (5.0, 30.0, 3600.0, 1.0, 0.5, 0.2, 0.0, 1.0, 1.0, False)
    assert c.quorum == 7
    assert (c.fidelity, c.turn_accel, c.goal_tolerance, c.interference_mode, c.blocking) == (
        "graph",
        0.0,
        0.0,
        "pause",
        "none",
    )


def test_fidelity_preset_resolves_and_explicit_fields_win():
    """ "ros" sets the reference constants; an explicit field overrides; JSON keeps the
    resolved values so the config replays exactly; changing fidelity re-applies the preset."""
    r = PatrolConfig(fidelity="ros")
    assert (r.turn_accel, r.goal_tolerance, r.interference_mode, r.blocking) == (
        0.75,
        0.40,
        "ros",
        "yield",
    )
    o = PatrolConfig(fidelity="ros", turn_accel=2.0)
    assert (o.turn_accel, o.goal_tolerance) == (2.0, 0.40)
    assert PatrolConfig.from_json(o.to_json()) == o
    assert PatrolConfig().replace(fidelity="ros") == r
    assert r.replace(fidelity="graph") == PatrolConfig()
    assert r.replace(fidelity="graph", goal_tolerance=0.1).goal_tolerance == 0.1
    assert r.replace(noise=0.1).interference_mode == "ros"  # other changes keep the values
    with pytest.raises(ValueError, match="fidelity"):
        PatrolConfig(fidelity="stage")
    with pytest.raises(ValueError, match="interference_mode"):
        PatrolConfig(interference_mode="stop")
    with pytest.raises(ValueError, match="goal_tolerance"):
        PatrolConfig(goal_tolerance=-1.0)


def test_frozen():
    """A config cannot be mutated in place."""
    with pytest.raises(dataclasses.FrozenInstanceError):
        PatrolConfig().noise = 0.5  # type: ignore[misc]


def test_json_round_trip():
    """to_json / from_json give back an equal config, tuples included."""
    c = PatrolConfig(
        n_robots=3,
        start_vertices=(1, 2, 3),
        anomalies=(4, 5),
        noise=0.1,
        robot_noise=(0.0, 0.1, 0.2),
    )
    assert PatrolConfig.from_json(c.to_json()) == c


def test_replace_rejects_unknown_option():
    """replace() names a misspelt option instead of ignoring it."""
    with pytest.raises(TypeError, match="penalise_by_tim"):
        PatrolConfig().replace(penalise_by_tim=True)


@pytest.mark.parametrize(
    "field, value",
    [
        ("noise", 1.5),
        ("noise", -0.01),
        ("comm_range", -1.0),
        ("comm_timeout", 0.0),
        ("duration", 0.0),
        ("speed", float("inf")),
        ("n_robots", 1.5),
        ("visit_on_pass", 1),
        ("reward", "fun"),
        ("anomalies", "everywhere"),
        ("anomalies", (1, 1)),
    ],
)
def test_invalid_values(field, value):
    """Each out-of-range value raises ValueError naming the field."""
    with pytest.raises(ValueError, match=field):
        PatrolConfig(**{field: value})


def test_start_vertices_must_match_team():
    """start_vertices needs exactly one vertex per robot."""
    with pytest.raises(ValueError, match="one vertex per robot"):
        PatrolConfig(n_robots=3, start_vertices=(0, 1))
