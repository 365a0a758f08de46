"""A hand-built world config is held to the rules a PatrolConfig applies (sim/world_checks.py):
a sub-config checks each of its values when it is built, a WorldConfig the relations between
them, the simulator what needs the map; each error names the field and its flat option, with
the same "must be" text as the flat option's error (one rule, written once)."""

from __future__ import annotations

import copy
import dataclasses
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import patrol_env
from patrol_env.config import ConfigError, PatrolConfig
from patrol_env.config_layers import ENV_GROUPS, EnvConfig
from patrol_env.sim.core import PatrolSim
from patrol_env.sim.world_checks import WORLD_CHOICES, WORLD_FLAGS, WORLD_NUMBERS
from patrol_env.sim.world_config import WORLD_PLACES, LossModel, WorldConfig

SETTINGS = settings(max_examples=60, deadline=None, database=None)
BASE = PatrolConfig(n_robots=3, duration=600.0, message_channel="agent_loop")


def _with(obj, flat: str, value, path=None):
    """``obj`` (a world config) with the flat option ``flat`` set to ``value`` at its place
    (or at ``path`` below ``obj``), every config on the way rebuilt (so each runs its checks)."""
    head, *rest = WORLD_PLACES[flat].split(".") if path is None else path
    inner = value if not rest else _with(getattr(obj, head), flat, value, rest)
    return dataclasses.replace(obj, **{head: inner})


def _owner_name(flat: str) -> str:
    """How the error of a hand-built config names ``flat`` (a regex): the sub-config's class
    and field and the flat option, or the loss model's field (a LossModel does not know which
    of the two it is); an index into a sequence follows each."""
    at = r"(?:\[\d+\])*"
    place = WORLD_PLACES[flat].split(".")
    if len(place) == 3:
        return rf"LossModel\.{place[2]}{at}"
    owner = "WorldConfig" if len(place) == 1 else type(getattr(BASE.world, place[0])).__name__
    return rf"{owner}\.{place[-1]}{at} \(flat option {flat}{at}\)"


def _must(exc: BaseException) -> str:
    return str(exc).split(": must be ", 1)[1]


def _same_rule(flat: str, bad) -> None:
    """The hand-built config refuses ``bad`` naming its field, with the flat option's text."""
    with pytest.raises(ConfigError, match=rf"^PatrolConfig\.{flat}(?:\[\d+\])* = ") as flat_err:
        BASE.replace(**{flat: bad})
    with pytest.raises(ConfigError, match=rf"^{_owner_name(flat)} = ") as world_err:
        _with(BASE.world, flat, bad)
    assert _must(world_err.value) == _must(flat_err.value)


def _out_of_range(lo, hi, lo_open, zero):
    below = st.floats(max_value=lo, exclude_max=not lo_open, allow_nan=False, allow_infinity=False)
    if zero:
        below = below.filter(lambda x: x != 0)
    return st.one_of(
        below,
        st.floats(min_value=hi, exclude_min=True, allow_nan=False, allow_infinity=False),
        st.sampled_from([float("nan"), float("inf"), "1.0", True, [1.0]]),
    )


@st.composite
def bad_numbers(draw):
    flat = draw(st.sampled_from(sorted(WORLD_NUMBERS)))
    return flat, draw(_out_of_range(*WORLD_NUMBERS[flat]))


@SETTINGS
@given(bad_numbers())
def test_a_number_out_of_range_is_refused_by_its_one_rule(case):
    flat, bad = case
    _same_rule(flat, bad)


@SETTINGS
@given(
    st.sampled_from(sorted(WORLD_CHOICES)),
    st.one_of(st.text(max_size=12), st.integers(), st.booleans()),
)
def test_an_unknown_mode_string_is_refused_by_its_one_rule(flat, bad):
    if bad in WORLD_CHOICES[flat]:
        return
    _same_rule(flat, bad)


@SETTINGS
@given(
    st.sampled_from(WORLD_FLAGS),
    st.one_of(st.integers(0, 1), st.sampled_from(["True", 1.0])),
)
def test_a_flag_that_is_not_a_bool_is_refused_by_its_one_rule(flat, bad):
    _same_rule(flat, bad)


@SETTINGS
@given(
    st.sampled_from(["n_robots", "n_anomalies", "interference_resend_limit"]),
    st.one_of(st.integers(max_value=-1), st.floats(allow_nan=False), st.sampled_from(["3"])),
)
def test_a_bad_count_is_refused_by_its_one_rule(flat, bad):
    _same_rule(flat, bad)


@pytest.mark.parametrize(
    ("flat", "bad"),
    [
        ("start_vertices", "first"),
        ("start_vertices", (0, -1, 2)),
        ("anomalies", (3, 3)),
        ("robot_noise", (0.1, 2.0, 0.0)),
        ("vertex_noise", "01"),
        ("message_gilbert_elliott", (0.1, 0.9, 0.5)),
        ("anomaly_schedule", ((0.0, 1, 1),)),
        ("failures", ((-1.0, 0),)),
        ("failure_recovery_time", 0.0),
        ("map", ""),
    ],
)
def test_a_bad_sequence_or_name_is_refused_by_its_one_rule(flat, bad):
    _same_rule(flat, bad)


@pytest.mark.parametrize(
    ("changes", "field", "must"),
    [
        ({"failures": ((1.0, 3),)}, r"faults\.schedule\[0\]\[1\]", r"an integer in \[0, 2\]"),
        ({"start_vertices": (0, 1)}, r"start_vertices", r"one vertex per robot"),
        ({"robot_noise": (0.1,)}, r"perception\.robot_noise", r"3 numbers"),
        ({"blocking": "none", "narrow_passages": True}, r"interference\.narrow_passages", None),
        ({"comm_timeout": 1e-3, "duration": 1e8}, r"comm\.timeout", None),
        ({"exchange_loss_model": "gilbert_elliott"}, r"comm\.exchange_loss\.gilbert_elliott", None),
        ({"message_loss": 0.5, "message_channel": "global"}, r"comm\.message_loss\.p", None),
        ({"anomaly_appear_rate": 1.0, "anomaly_appear_time": 5.0}, r"anomalies\.appear_time", None),
    ],
)
def test_a_relation_between_values_is_checked_by_the_world_config(changes, field, must):
    """Each value fine on its own, the pair not: the WorldConfig refuses it, naming the field,
    as the PatrolConfig does naming the flat option."""
    world = BASE.world
    *first, (flat, v) = changes.items()
    for f, value in first:
        world = _with_unchecked(world, f, value)
    with pytest.raises(ConfigError, match=rf"^WorldConfig\.{field}\W") as err:
        _with(world, flat, v)
    with pytest.raises(ConfigError) as flat_err:
        BASE.replace(**changes)
    if must is not None:
        assert re.search(must, str(err.value))
    world_text = re.sub(r"^\S+ \(flat option [^)]*\)", "", str(err.value))
    flat_text = re.sub(r"^PatrolConfig\.[\w\[\]]+", "", str(flat_err.value))
    assert world_text == flat_text


def _with_unchecked(world, flat, value):
    """``world`` with one value set (its sub-configs checked, the relations not: the
    WorldConfig is copied, and rebuilt with its checks by the next :func:`_with`)."""
    head, *rest = WORLD_PLACES[flat].split(".")
    inner = value if not rest else _with(getattr(world, head), flat, value, rest)
    out = copy.copy(world)
    object.__setattr__(out, head, inner)
    return out


def test_a_start_vertex_out_of_the_map_is_refused_by_the_simulator():
    g = patrol_env.resolve_map("office")
    world = _with(BASE.world, "start_vertices", (0, 1, 99))
    with pytest.raises(
        ConfigError,
        match=r"^WorldConfig\.start_vertices \(flat option start_vertices\) = .*vertex 99",
    ):
        PatrolSim(g, world, (0, 1, 99), None)
    with pytest.raises(ConfigError, match=r"^PatrolSim start_vertices = \(0, 1, 40\)"):
        PatrolSim(g, BASE.world, (0, 1, 40), None)
    with pytest.raises(ConfigError, match=r"^PatrolSim anomalies = \(2, 2\)"):
        PatrolSim(g, BASE.world, (0, 1, 2), (2, 2))
    with pytest.raises(ConfigError, match=r"^WorldConfig\.motion = None: must be"):
        dataclasses.replace(BASE.world, motion=None)
    with pytest.raises(ConfigError, match=r"^LossModel\.kind = 'burst'"):
        LossModel("burst")


def _env_options(cfg: PatrolConfig) -> dict:
    """The env layer's flat options of ``cfg``."""
    names = {f.metadata["flat"] for f in dataclasses.fields(EnvConfig) if f.metadata["flat"]}
    for cls in ENV_GROUPS.values():
        names |= {f.metadata["flat"] for f in dataclasses.fields(cls)}
    return {k: getattr(cfg, k) for k in names}


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"fidelity": "ros", "noise": 0.1, "failures": [(9.0, 2), (3.0, 0)]},
        {"fidelity": "fork", "exchange_loss": 0.2, "robot_noise": [0.0, 0.1, 0.2, 0.0]},
        {
            "fidelity": "ros_2014",
            "message_channel": "agent_loop",
            "message_loss_model": "gilbert_elliott",
            "message_gilbert_elliott": (0.1, 0.9, 0.5, 2.0),
            "anomaly_schedule": [(10.0, 3, 1)],
            "start_vertices": [0, 5, 9, 12],
        },
    ],
)
def test_a_good_world_config_round_trips(options):
    """A world built from a PatrolConfig passes its own checks unchanged, rebuilt field by
    field by hand, and back through the flat options."""
    cfg = PatrolConfig(n_robots=4, **options)
    w = cfg.world
    fields = {f.name: getattr(w, f.name) for f in dataclasses.fields(w)}
    assert WorldConfig(**fields) == w
    assert dataclasses.replace(w) == w
    flat = w.flat_options()
    assert set(flat) == set(WORLD_PLACES)
    back = PatrolConfig(**flat, **_env_options(cfg))
    assert back == cfg and back.world == w
    assert PatrolConfig.from_dict(back.to_dict()).world == w


def test_a_hand_built_world_config_runs_as_the_env_s():
    """The simulator built from a hand-built (checked) world runs the env's episode."""
    cfg = BASE.replace(noise=0.1)
    g = patrol_env.resolve_map("office")
    world = WorldConfig(
        **{f.name: getattr(cfg.world, f.name) for f in dataclasses.fields(WorldConfig)}
    )
    env = patrol_env.make("office", config=cfg)
    env.reset(seed=4)
    sim = PatrolSim(g, world, env.sim.start_vertices, env.sim.fixed_anomalies)
    sim.reset(np.random.default_rng(0))
    assert sim.cfg == env.sim.cfg
