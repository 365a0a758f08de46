"""Property-based fuzzing of the input surfaces (docs/robustness.md; the long run is benchmarks/fuzz.py).

Each property: any input either works and was well-formed, or raises the package's own error
type -- never another exception, never a silent coercion.
"""

from __future__ import annotations

import dataclasses
import re
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import patrol_env
from patrol_env.config import (
    FIDELITY_PRESETS,
    PRESET_FIELDS,
    ConfigError,
    PatrolConfig,
    UnknownOptionError,
)
from patrol_env.env import ActionError
from patrol_env.maps import MapError, builtin_map, load_graph, save_graph

SETTINGS = settings(
    max_examples=150,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
UINT = re.compile(r"[0-9]+")
REAL = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
ASCII_WS = re.compile(r"[ \t\n\v\f\r]+")


# ---- the .graph reader -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ring_text(tmp_path_factory):
    p = tmp_path_factory.mktemp("fz") / "ring.graph"
    save_graph(builtin_map("ring", n=4), p)
    return p.read_text()


hostile_token = st.one_of(
    st.text(min_size=1, max_size=12).filter(lambda t: not ASCII_WS.search(t)),
    st.sampled_from(
        [
            "-1",
            "0",
            "1e308",
            "1e-320",
            "nan",
            "inf",
            "1_0",
            "١٢",
            "12.0",
            "9" * 400,
            "4294967296",
            "0x1A",
            "+3",
            "\u00a03",
            ".5",
            "1e",
            "5.",
        ]
    ),
    st.integers(-(10**12), 10**12).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)


def _structure_ok(text: str, g) -> bool:
    """The accepted file's numeric tokens follow the strict grammar, in the file's structure."""
    toks = [t for t in ASCII_WS.split(text) if t]
    if not all(UINT.fullmatch(t) for t in toks[:3]) or not all(
        REAL.fullmatch(t) for t in toks[3:6]
    ):
        return False
    i = 6
    for _ in range(g.n_vertices):
        vid, x, y, k = toks[i : i + 4]
        if not (
            UINT.fullmatch(vid) and UINT.fullmatch(k) and REAL.fullmatch(x) and REAL.fullmatch(y)
        ):
            return False
        i += 4
        for _ in range(int(k)):
            if not (UINT.fullmatch(toks[i]) and REAL.fullmatch(toks[i + 2])):
                return False
            i += 3
    return i == len(toks)


@SETTINGS
@given(data=st.data())
@pytest.mark.slow
def test_mutated_graph_files_load_or_raise_map_error(ring_text, tmp_path, data):
    toks = [t for t in ASCII_WS.split(ring_text) if t]
    for _ in range(data.draw(st.integers(1, 3))):
        i = data.draw(st.integers(0, len(toks) - 1))
        op = data.draw(st.sampled_from(["replace", "delete", "insert"]))
        if op == "replace":
            toks[i] = data.draw(hostile_token)
        elif op == "delete" and len(toks) > 1:
            del toks[i]
        else:
            toks.insert(i, data.draw(hostile_token))
    sep = data.draw(st.sampled_from([" ", "\n", "\t", " \u00a0", "\u2003"]))
    text = sep.join(toks) + "\n"
    p = tmp_path / "m.graph"
    p.write_text(text, encoding="utf-8")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            g = load_graph(p)
    except MapError as exc:
        assert str(p) in str(exc)
        return
    assert _structure_ok(text, g), text


# ---- config values -----------------------------------------------------------------------------
FIELDS = [f for f in PatrolConfig.__dataclass_fields__ if f != "map"]
value = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**3), 10**3),
    st.integers(-(10**500), 10**500),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(1e-320, 1e-2),
    st.text(max_size=4),
    st.binary(max_size=3),
    st.complex_numbers(max_magnitude=10),
    st.lists(st.integers(0, 50), max_size=9),
    st.lists(st.floats(0, 1), max_size=9),
    st.dictionaries(st.integers(0, 8), st.floats(0, 1), max_size=3),
    st.sampled_from(["random", "any", "keep", "visit", "0,1", "01"]),
    st.integers(0, 40).map(np.int64),
    st.floats(0, 10).map(np.float64),
)
NUMBER_KINDS = (int, float)
# every boolean field, read off the dataclass (a hand list missed narrow_passages and recovery)
BOOL_FIELDS = {f.name for f in dataclasses.fields(PatrolConfig) if "bool" in str(f.type)}


def _kind_ok(name: str, given, stored, fidelity: str = "graph") -> bool:
    if given is None and name in PRESET_FIELDS:  # None = the fidelity preset's value
        return stored == FIDELITY_PRESETS[fidelity][name]
    if given is None and PatrolConfig.__dataclass_fields__[name].default is None:
        return stored is None  # a field whose default is None (e.g. anomaly_schedule)
    if name in BOOL_FIELDS:
        return isinstance(given, bool) and stored is given
    if name in (
        "action_mode",
        "reward",
        "invalid_action",
        "fidelity",
        "interference_mode",
        "blocking",
        "obs_mode",
        "failure_mode",
        "obs_idleness",
    ):
        return isinstance(given, str) and stored == given
    if name == "failures":  # (time, robot) pairs, stored sorted as a tuple of tuples
        return isinstance(given, list) and stored == tuple(
            sorted((float(t), int(r)) for t, r in given)
        )
    if name == "anomaly_schedule":  # (time, vertex, on) changes, stored as a tuple of tuples
        return isinstance(given, list) and stored == tuple(
            (float(t), int(v), int(on)) for t, v, on in given
        )
    if name == "max_vertices" and given is None:
        return stored is None
    if name in ("start_vertices", "anomalies", "robot_noise"):
        if given is None or given == "random":
            return stored == given
        return isinstance(given, list) and stored == tuple(given)
    if isinstance(given, np.generic):
        given = given.item()
    return type(given) in NUMBER_KINDS and type(stored) is type(given) and stored == given


@SETTINGS
@given(kw=st.dictionaries(st.sampled_from(FIELDS), value, min_size=1, max_size=3))
@pytest.mark.slow
def test_config_values_are_taken_exactly_or_raise_config_error(kw):
    try:
        cfg = PatrolConfig(n_robots=3).replace(**kw)
        env = patrol_env.make(builtin_map("ring", n=6), config=cfg)
    except (ConfigError, UnknownOptionError) as exc:
        assert "PatrolConfig" in str(exc)
        return
    for k, v in kw.items():
        assert _kind_ok(k, v, getattr(env.config, k), env.config.fidelity), (
            k,
            v,
            getattr(env.config, k),
        )
    env.reset(seed=0)
    for _ in range(10):  # an accepted config runs (no hang, no crash)
        if not env.agents:
            break
        env.step(
            {
                a: int(np.flatnonzero(env.unwrapped.action_mask(i))[0])
                for i, a in enumerate(env.possible_agents)
            }
        )


# ---- env.step actions --------------------------------------------------------------------------
action = st.one_of(
    st.integers(-3, 8),
    st.integers(-(10**40), 10**40),
    st.floats(allow_nan=True),
    st.text(max_size=3),
    st.binary(max_size=2),
    st.none(),
    st.booleans(),
    st.lists(st.integers(0, 5), max_size=2),
    st.complex_numbers(max_magnitude=5),
    st.integers(0, 5).map(np.int32),
    st.integers(0, 5).map(np.array),
    st.floats(0, 5).map(np.float64),
)


@pytest.fixture(scope="module")
def ring():
    return builtin_map("ring", n=6)


@SETTINGS
@given(
    acts=st.dictionaries(
        st.sampled_from(["robot_0", "robot_1", "robot_2", "robot_9", "x"]), action, max_size=4
    ),
    mode=st.sampled_from(["raise", "keep"]),
)
@pytest.mark.slow
def test_step_takes_integers_or_raises_action_error_and_changes_nothing(ring, acts, mode):
    env = patrol_env.make(
        ring, n_robots=3, start_vertices=(0, 2, 4), invalid_action=mode, interference_mode="none"
    )
    env.reset(seed=0)
    sim = env.unwrapped.sim
    before = (sim.now, tuple(sim.goal), tuple(sim.pending), sim.invalid_actions)
    try:
        env.step(acts)
    except ActionError:
        assert (sim.now, tuple(sim.goal), tuple(sim.pending), sim.invalid_actions) == before
        env.step({"robot_0": 1, "robot_1": 3, "robot_2": 5})  # a retry works
        return
    for a, x in acts.items():
        assert a in env.possible_agents
        assert (
            isinstance(x, (int, np.integer))
            and not isinstance(x, bool)
            or isinstance(x, np.ndarray)
            and x.ndim == 0
            and x.dtype.kind in "iu"
        ), (a, x)


# ---- the long fuzz script stays runnable -------------------------------------------------------
def test_fuzz_script_small_run_counts_no_bugs(capsys):
    """benchmarks/fuzz.py with 40 cases per surface (config, actions, and maps on the packaged
    patrolling_sim maps): it prints one count line per surface and exits 0 (no foreign crash, hang
    or silent coercion)."""
    import importlib.util
    from pathlib import Path

    from tests.helpers import MAPS_DIR

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "fuzz.py"
    spec = importlib.util.spec_from_file_location("patrol_fuzz", path)
    fuzz = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fuzz)
    surfaces = ["config", "actions", "maps"]
    for s in surfaces:
        assert fuzz.main(["--cases", "40", "--surface", s, "--maps-dir", str(MAPS_DIR)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == surfaces
    assert all("cases     40" in ln and "foreign-type crashes   0" in ln for ln in lines)
