"""Property-based fuzzing of the entry points around the episode paths (docs/robustness.md,
Entry points; the long run is ``benchmarks/fuzz.py --surface batch|torchrl|cli``): the batched
env's constructor, reset and sampled-maps step, the TorchRL env's constructor, the command
line and study files.

A case passes if it runs (and an oracle finds the input well-formed), or if the project raises
its own error type naming what and where, leaving the object as it was.  Anything else (a
foreign exception, a coerced value, a partial effect) fails the property.
"""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import patrol_env
from patrol_env.cli import main as cli_main
from patrol_env.cliargs import ArgumentError
from patrol_env.config import ConfigError, UnknownOptionError
from patrol_env.maps import MapError
from patrol_env.study.spec import StudyError, load_toml
from patrol_env.validate import InputError

OWN = (InputError, ConfigError, UnknownOptionError, MapError, StudyError, ArgumentError)
SETTINGS = settings(
    max_examples=40,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

hostile = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-3, 10),
    st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=6),
    st.binary(max_size=3),
    st.sampled_from(
        [
            np.int64(2),
            np.int64(-1),
            np.uint8(3),
            np.float64(2.0),
            np.bool_(True),
            "same_step",
            "disabled",
            "ring",
            ("ring", 2),
            ("ring", "2"),
            ("ring",),
            [("ring", 2)],
            ["ring", ("office", 3)],
            {"office": 3},
            [None],
            [1, 0],
            [2, 0],
            [True, False],
            np.array([1, 0]),
            np.array([0.5, 1.0]),
            10**6,
        ]
    ),
    st.lists(st.integers(-1, 3), max_size=3),
)


def is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def snapshot(benv) -> tuple:
    return (
        benv._base_seed,
        tuple(benv._episode.tolist()),
        tuple(benv._done.tolist()),
        benv._token,
        tuple((s.sim.now, tuple(s.sim.vertex)) for s in benv._slots),
        benv._state.tobytes(),
    )


# ---- the batched env ---------------------------------------------------------------------------
@SETTINGS
@given(
    st.dictionaries(
        st.sampled_from(["num_envs", "max_robots", "copy", "autoreset_mode", "maps"]),
        hostile,
        max_size=3,
    )
)
def test_make_batch_takes_well_formed_arguments_or_says_which_is_not(kw):
    n = kw.pop("num_envs", 2)
    try:
        benv = patrol_env.make_batch("office", n, duration=60.0, **kw)
    except OWN:
        return
    assert is_int(n) and benv.num_envs == n
    if kw.get("max_robots") is not None:
        assert is_int(kw["max_robots"]) and benv.N == kw["max_robots"]
    if "copy" in kw:
        assert isinstance(kw["copy"], (bool, np.bool_))
    if isinstance(kw.get("maps"), str):
        assert all(s.env.graph.name == kw["maps"] for s in benv._slots)
    benv.reset(seed=0)
    benv.step(benv._mask.argmax(-1))


@pytest.fixture(scope="module")
def batch():
    benv = patrol_env.make_batch("office", 3, duration=120.0, autoreset_mode="disabled")
    benv.reset(seed=1)
    return benv


@SETTINGS
@given(
    seed=st.one_of(st.none(), hostile),
    options=st.one_of(st.none(), hostile, st.fixed_dictionaries({"reset_mask": hostile})),
)
def test_batch_reset_is_all_or_nothing(batch, seed, options):
    before = snapshot(batch)
    try:
        batch.reset(seed=seed, options=options)
    except OWN:
        assert snapshot(batch) == before
        return
    if seed is not None:
        assert is_int(seed) and seed >= 0 and batch._base_seed == seed
    mask = options.get("reset_mask") if isinstance(options, dict) else None
    if mask is not None:
        arr = np.asarray(mask)
        assert arr.dtype == np.bool_ or (arr.dtype.kind in "iu" and np.isin(arr, (0, 1)).all())


class Draws:
    """A maps callable whose entries come from hypothesis: office with 1 to 3 robots, or
    an entry too large for the padding or not an entry at all."""

    def __init__(self, data) -> None:
        self.data = data

    def __call__(self, rng):
        return self.data.draw(
            st.one_of(
                st.tuples(st.just("office"), st.integers(1, 3)),
                st.sampled_from([("office", 4), 5, ("office", "3"), None, {"office": 2}]),
            )
        )


@SETTINGS
@given(st.data())
def test_a_sampled_maps_batch_step_is_all_or_nothing(data):
    V = patrol_env.make("office").n_vertices
    try:
        benv = patrol_env.make_batch(
            "office", 2, maps=Draws(data), max_robots=3, max_vertices=V, duration=15.0
        )
        benv.reset(seed=0)
    except OWN:
        return
    for _ in range(data.draw(st.integers(1, 20))):
        before = snapshot(benv)
        try:
            benv.step(benv._mask.argmax(-1))
        except OWN:
            assert snapshot(benv) == before
            return


# ---- the TorchRL env ---------------------------------------------------------------------------
metric_values = st.one_of(
    st.none(),
    st.sampled_from(
        [
            "time_avg_idleness",
            "time_avg_idlness",
            ("avg_idleness", "worst_idleness"),
            ["f_score", "f_score"],
            ("quorum",),
            5,
            [1],
            b"avg_idleness",
            {"avg_idleness": 1},
            ("AVG_IDLENESS",),
        ]
    ),
    st.text(max_size=8),
    st.lists(st.text(max_size=8), max_size=2),
)


@settings(SETTINGS, max_examples=25)
@given(
    metrics=metric_values,
    extra=st.dictionaries(
        st.sampled_from(["autoreset_mode", "copy", "max_robots"]), hostile, max_size=1
    ),
    seed=st.one_of(st.just(0), hostile),
)
def test_torchrl_env_takes_well_formed_arguments_or_says_which_is_not(metrics, extra, seed):
    pytest.importorskip("torchrl")
    from patrol_env.integrations.torchrl import PatrolTorchRLEnv
    from patrol_env.sim.registry import METRICS

    try:
        env = PatrolTorchRLEnv("office", 2, episode_metrics=metrics, duration=30.0, **extra)
        env.set_seed(seed)
    except OWN:
        return
    names = (metrics,) if isinstance(metrics, str) else tuple(metrics or ())
    assert env.episode_metrics == names and all(m in METRICS for m in names)
    assert seed is None or (is_int(seed) and seed >= 0)
    td = env.reset()
    assert all(("episode", m) in td.keys(True) for m in names)


# ---- the command line and study files ----------------------------------------------------------
cli_value = st.one_of(
    st.sampled_from(
        ["0", "1", "-1", "2.7", "abc", "nan", "inf", "99999999999", "0-99999999999", "3-1"]
        + ["1,1", "true", "none", "0x10", "office", "any", "yield", "30,0,12", "1,a", "\u00a0"]
    ),
    st.text(alphabet="0123456789-,.e", max_size=6),
)
fields = st.sampled_from(
    ["noise", "n_robots", "action_mode", "blocking", "narrow_passages", "obs_mode", "nosuch"]
)


def run_cli(argv) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = cli_main(argv)
        except SystemExit as e:  # argparse's usage error: exit code 2
            rc = e.code
    return rc, err.getvalue()


@settings(SETTINGS, max_examples=30)
@given(
    cmd=st.sampled_from(["run", "study"]),
    alg=st.sampled_from(["RAND", "SEBS", "GBS", "CBLS", "nope"]),
    seeds=st.one_of(st.none(), cli_value),
    param=st.one_of(st.none(), st.tuples(st.sampled_from(["G1", "G2", "nosuch"]), cli_value)),
    sets=st.lists(st.tuples(fields, cli_value), max_size=2),
)
def test_cli_runs_or_refuses_in_one_line(cmd, alg, seeds, param, sets):
    argv = [cmd, "--alg", alg, "--duration", "20"]
    if cmd == "study":
        argv.insert(1, "--dry-run")
        if seeds is not None:
            argv += ["--seeds", seeds]
        if param is not None:
            argv += ["--param", f"{alg}.{param[0]}={param[1]}"]
    for k, v in sets:
        argv += ["--set", f"{k}={v}"]
    rc, err = run_cli(argv)
    assert "Traceback" not in err
    assert rc in (0, 2), err
    if rc == 2 and "usage:" not in err:
        assert len(err.strip().splitlines()) == 1 and err.startswith(f"patrol-env {cmd}: error:")


toml_value = st.sampled_from(
    ["5", '"x"', "[1, 2]", "{a = 1}", "-1", "1.5", "true", "[]", "99999999999", '["RAND"]']
    + ['["RAND", "NOPE"]', '{map = "office"}', "{noise = [0, 0.1]}", "{none = {}}", "[0.5]"]
    + ["{RAND = {x = 1}}", "{duration = 30}", "{a = {noise = 0.1}}", "[-1]", "[1.5]"]
)
toml_key = st.sampled_from(
    ["name", "algorithms", "seeds", "grid", "config", "params", "trajectory_seeds"]
    + ["conditions", "study", "nosuchkey"]
)


@settings(SETTINGS, max_examples=60)
@given(st.dictionaries(toml_key, toml_value, min_size=1, max_size=4))
def test_a_study_file_loads_or_is_one_study_error(tmp_path_factory, table):
    p = tmp_path_factory.mktemp("toml") / "s.toml"
    p.write_text("".join(f"{k} = {v}\n" for k, v in table.items()))
    try:
        spec = load_toml(p)
    except StudyError as e:
        assert "\n" not in str(e)
        return
    assert spec.n_jobs >= 1
    assert all(is_int(s) and s >= 0 for s in spec.seeds + spec.trajectory_seeds)
