"""Every entry point checks what it is given with the one rule of its kind
(patrol_env/validate.py), and a rejected call changes nothing (docs/robustness.md, Entry
points)."""

from __future__ import annotations

import numpy as np
import pytest

import patrol_env
from patrol_env.cli import main as cli_main
from patrol_env.config import ConfigError, PatrolConfig
from patrol_env.study.spec import StudyError, StudySpec, load_toml
from patrol_env.validate import MAX_NUM_ENVS, InputError

SHORT = {"duration": 200.0}


def snapshot(benv):
    """What a rejected call must leave as it was: base seed, counters, episodes, buffers."""
    return (
        benv._base_seed,
        benv._episode.copy(),
        benv._done.copy(),
        [s.sim.now for s in benv._slots],
        [tuple(s.sim.vertex) for s in benv._slots],
        benv._state.copy(),
        benv._token,
    )


def same(a, b) -> bool:
    return all(np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y for x, y in zip(a, b))


# ---- seeds ----------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [-1, float("nan"), 2.7, 2.0, True, "3", b"1", 1 + 0j])
def test_a_bad_seed_is_refused_everywhere_and_changes_nothing(bad):
    benv = patrol_env.make_batch("office", 2, **SHORT)
    benv.reset(seed=3)
    benv.step(np.zeros((2, benv.N), dtype=int) + benv._mask.argmax(-1))
    before = snapshot(benv)
    with pytest.raises(InputError, match=r"reset\(seed=...\)"):
        benv.reset(seed=bad)
    assert same(before, snapshot(benv))
    env = patrol_env.make("office", **SHORT)
    env.reset(seed=1)
    t0, token = env.sim.now, env._step_token
    with pytest.raises(InputError, match=r"reset\(seed=...\)"):
        env.reset(seed=bad)
    assert (env.sim.now, env._step_token) == (t0, token)


def test_numpy_integer_seeds_equal_python_ones():
    a, b = patrol_env.make_batch("office", 2, **SHORT), patrol_env.make_batch("office", 2, **SHORT)
    oa, _ = a.reset(seed=np.int64(7))
    ob, _ = b.reset(seed=7)
    assert np.array_equal(oa["state"], ob["state"]) and a._base_seed == 7
    e1, e2 = patrol_env.make("office"), patrol_env.make("office")
    e1.reset(seed=np.uint32(5))
    e2.reset(seed=5)
    assert e1.sim.start_vertices == e2.sim.start_vertices


# ---- constructor arguments ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw, where",
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": MAX_NUM_ENVS + 1}, "num_envs"),
        ({"num_envs": 2.0}, "num_envs"),
        ({"num_envs": "2"}, "num_envs"),
        ({"max_robots": "8"}, "max_robots"),
        ({"max_robots": 8.9}, "max_robots"),
        ({"max_robots": 10**6}, "max_robots"),
        ({"max_robots": True}, "max_robots"),
        ({"copy": "no"}, "copy"),
        ({"copy": 0}, "copy"),
        ({"autoreset_mode": "next_step"}, "autoreset_mode"),
        ({"autoreset_mode": ["same_step"]}, "autoreset_mode"),
        ({"maps": 5}, "maps"),
        ({"maps": [("office",)]}, "maps"),
        ({"maps": [("office", 2, 3)]}, "maps"),
        ({"maps": [("office", "3")]}, "n_robots"),
        ({"maps": [("office", 0)]}, "n_robots"),
        ({"maps": {"office": 3}}, "maps"),
        ({"maps": []}, "maps"),
        ({"maps": [None]}, "maps"),
        ({"maps": [("office", 4)], "max_robots": 3}, "padding"),
    ],
)
def test_bad_batch_arguments_are_refused_naming_the_argument(kw, where):
    n = kw.pop("num_envs", 2)
    with pytest.raises(InputError, match=where):
        patrol_env.make_batch("office", n, **kw)


def test_map_specs_mean_what_they_say():
    """A string is one map (not its letters), a (map, n) pair keeps its team size, a list mixes
    both."""
    benv = patrol_env.make_batch("office", 2, maps="ring", **SHORT)
    benv.reset(seed=0)
    assert {s.env.n_vertices for s in benv._slots} == {patrol_env.make("ring").n_vertices}
    benv = patrol_env.make_batch("office", 2, maps=("ring", 3), **SHORT)
    benv.reset(seed=0)
    assert benv.N == 3 and {s.n for s in benv._slots} == {3}
    benv = patrol_env.make_batch("office", 4, maps=["ring", ("office", 2)], **SHORT)
    assert benv.N == 8  # office's default team of 8 robots (the ring entry) pads the batch


def test_buffers_beyond_the_bound_are_refused_before_allocating():
    with pytest.raises(InputError, match="MAX_BATCH_BYTES"):
        patrol_env.make_batch(
            "office", MAX_NUM_ENVS, obs_mode="graph", max_vertices=4096, max_robots=1024
        )


# ---- reset options and masks -------------------------------------------------------------------
@pytest.mark.parametrize(
    "options, what",
    [
        ("abc", "options"),
        (["reset_mask"], "options"),
        ({"reset_msk": [1, 1]}, "did you mean 'reset_mask'"),
        ({"reset_mask": [2, 0]}, "reset_mask"),
        ({"reset_mask": [1, 0.5]}, "reset_mask"),
        ({"reset_mask": ["a", ""]}, "reset_mask"),
        ({"reset_mask": "10"}, "reset_mask"),
        ({"reset_mask": [True]}, "shape"),
        ({"reset_mask": [[True, False]]}, "shape"),
    ],
)
def test_bad_reset_options_change_nothing(options, what):
    benv = patrol_env.make_batch("office", 2, autoreset_mode="disabled", **SHORT)
    benv.reset(seed=4)
    before = snapshot(benv)
    with pytest.raises(InputError, match=what):
        benv.reset(seed=9, options=options)
    assert same(before, snapshot(benv))


def test_an_integer_mask_of_zeros_and_ones_resets_the_ones():
    benv = patrol_env.make_batch("office", 3, autoreset_mode="disabled", **SHORT)
    benv.reset(seed=4)
    episodes = benv._episode.copy()
    benv.reset(options={"reset_mask": np.array([1, 0, 1])})
    assert (benv._episode - episodes).tolist() == [1, 0, 1]


# ---- a sampled map too large for the padding ---------------------------------------------------
class GrowingMaps:
    """Two robots on office for the first ``small`` draws, then five (more than the padding)."""

    def __init__(self, small: int) -> None:
        self.calls, self.small = 0, small

    def __call__(self, rng):
        self.calls += 1
        return ("office", 2 if self.calls <= self.small else 5)


def test_a_step_checks_the_next_sampled_map_before_any_episode_advances():
    B = 3
    maps = GrowingMaps(small=1 + B)  # the constructor's probe and the first reset
    benv = patrol_env.make_batch(
        "office", B, maps=maps, max_robots=3, max_vertices=patrol_env.make("office").n_vertices
    )
    obs, _ = benv.reset(seed=0)
    before = snapshot(benv)
    acts = obs["action_mask"].argmax(-1)
    with pytest.raises(InputError, match="more than the padding"):
        benv.step(acts)
    assert same(before, snapshot(benv))


def test_a_reset_checks_every_drawn_map_before_starting_any():
    B = 3
    maps = GrowingMaps(small=1 + B + 1)  # probe, first reset, one more
    benv = patrol_env.make_batch(
        "office",
        B,
        maps=maps,
        max_robots=3,
        max_vertices=patrol_env.make("office").n_vertices,
        autoreset_mode="disabled",
    )
    benv.reset(seed=0)
    before = snapshot(benv)
    with pytest.raises(InputError, match="more than the padding"):
        benv.reset(seed=1)
    assert same(before, snapshot(benv))


# ---- the TorchRL env ---------------------------------------------------------------------------
def test_torchrl_episode_metrics_and_autoreset_mode():
    pytest.importorskip("torchrl")
    from patrol_env.integrations.torchrl import PatrolTorchRLEnv

    with pytest.raises(InputError, match="did you mean 'time_avg_idleness'"):
        PatrolTorchRLEnv("office", 2, episode_metrics=("time_avg_idlness",))
    with pytest.raises(InputError, match="summary metric"):
        PatrolTorchRLEnv("office", 2, episode_metrics=("false_alarm_rate",))
    with pytest.raises(InputError, match="episode_metrics"):
        PatrolTorchRLEnv("office", 2, episode_metrics=5)
    with pytest.raises(InputError, match="autoreset_mode is not an option here"):
        PatrolTorchRLEnv("office", 2, autoreset_mode="same_step")
    assert PatrolTorchRLEnv("office", 2, episode_metrics=None).episode_metrics == ()
    one = PatrolTorchRLEnv("office", 2, episode_metrics="time_avg_idleness")
    assert one.episode_metrics == ("time_avg_idleness",)  # one name, not its letters
    with pytest.raises(InputError, match="set_seed"):
        one.set_seed(-1)


# ---- config ------------------------------------------------------------------------------------
def test_narrow_passages_needs_yield_blocking():
    with pytest.raises(ConfigError, match="pass blocking='yield' too, or narrow_passages=False"):
        PatrolConfig(narrow_passages=True)
    with pytest.raises(ConfigError, match="narrow_passages"):
        PatrolConfig(fidelity="ros", blocking="none", narrow_passages=True)
    assert PatrolConfig(narrow_passages=True, blocking="yield").narrow_passages is True
    # not given: the preset's, which follows its blocking mode
    assert PatrolConfig(fidelity="ros").narrow_passages is True
    assert PatrolConfig(fidelity="ros", blocking="none").narrow_passages is False
    assert PatrolConfig(fidelity="ros").replace(blocking="none").narrow_passages is False


# ---- the command line and study files ----------------------------------------------------------
def one_line_error(capsys, argv) -> str:
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


def test_cli_run_action_mode_is_the_algorithms(capsys):
    err = one_line_error(capsys, ["run", "--alg", "RAND", "--set", "action_mode=any"])
    assert "action_mode='neighbors'" in err and "drop this --set" in err


@pytest.mark.parametrize("seeds", ["99999999999", "0-99999999999"])
def test_cli_refuses_too_many_seeds_before_listing_them(capsys, seeds):
    err = one_line_error(capsys, ["study", "--dry-run", "--seeds", seeds])
    assert "MAX_SEEDS" in err


@pytest.mark.filterwarnings("ignore:invalid value encountered in power:RuntimeWarning")
def test_dry_run_checks_parameters_as_a_run_would(capsys):
    argv = ["study", "--dry-run", "--alg", "SEBS", "--set", "duration=100", "--param"]
    err = one_line_error(capsys, [*argv, "SEBS.G2=abc"])
    assert "SEBS: parameter G2 = 'abc': must be a number" in err  # its default's kind
    assert cli_main([*argv, "SEBS.G2=50"]) == 0
    # the right kind, a value its first decisions refuse: the dry run plays them
    gbs = ["study", "--dry-run", "--alg", "GBS", "--set", "duration=100", "--param", "GBS.G1=-1"]
    err = one_line_error(capsys, gbs)
    assert "'GBS' with parameters {'G1': -1} cannot run on map 'office' with 8 robots" in err


@pytest.mark.parametrize(
    "text, what",
    [
        ("conditions = 5", "conditions = 5: must be a table"),
        ("grid = 5", "grid = 5"),
        ("config = 'x'", "config = 'x'"),
        ("params = 3", "params = 3"),
        ("[params]\nRAND = 5", "params.RAND = 5"),
        ("study = 4", "study = 4"),
        ("seeds = 10000000000", "a count of seeds must be in"),
        ("seeds = [1.5]", "seeds entry = 1.5"),
        ("seeds = [-1]", "seeds entry = -1"),
        ("trajectory_seeds = ['a']", "trajectory_seeds entry = 'a'"),
    ],
)
def test_study_file_defects_are_one_study_error(tmp_path, text, what):
    p = tmp_path / "s.toml"
    p.write_text(text + "\n")
    with pytest.raises(StudyError, match=what.replace("[", r"\[").replace("(", r"\(")):
        load_toml(p)


def test_too_many_jobs_are_refused_before_the_job_list_is_built():
    with pytest.raises(StudyError, match="MAX_JOBS"):
        StudySpec(
            algorithms=("RAND", "CR"),
            seeds=tuple(range(100_000)),
            grid={"noise": tuple(i / 100 for i in range(10))},
        )


def test_make_batch_names_the_single_map_when_it_is_refused():
    with pytest.raises(InputError, match="make_batch: map = 5"):
        patrol_env.make_batch(5, 2)


@pytest.mark.parametrize("kw", [{"workers": 0}, {"workers": 2.7}, {"workers": "2"}, {"limit": -1}])
def test_run_study_counts_are_checked_before_anything_runs(tmp_path, kw):
    from patrol_env.study import run_study

    db = tmp_path / "x.sqlite"
    with pytest.raises(InputError, match=next(iter(kw))):
        run_study(StudySpec(config=SHORT), db, quiet=True, **{"workers": 1, **kw})
    assert not db.exists()
