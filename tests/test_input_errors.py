"""Bad input gets the package's own error naming what and where (docs/robustness.md): the .graph reader,
config values, env.step actions and map names."""

from __future__ import annotations

import math
import re

import networkx as nx
import numpy as np
import pytest

import baselines
import patrol_env
from patrol_env.cli import main as cli_main
from patrol_env.config import MIN_REPEAT_TIME, ConfigError, PatrolConfig, UnknownOptionError
from patrol_env.env import ActionError
from patrol_env.maps import (
    MapError,
    builtin_map,
    from_networkx,
    load_graph,
    read_initial_poses,
    resolve_map,
    save_graph,
)
from tests.helpers import line_graph, patrolling_sim_map

GOOD = """3 100 100 0.1 0 0
0 10 10 2 1 E 10 2 N 10
1 20 10 2 0 W 10 2 NW 14
2 10 20 2 0 S 10 1 SE 14
"""


# ---- the .graph reader -------------------------------------------------------------------------
@pytest.mark.parametrize(
    "old, new, line, what",
    [
        ("3 100", "١٣ 100", 1, "vertex count"),  # Arabic-Indic digits: float() would take them
        ("3 100", "1_0 100", 1, "vertex count"),  # int() would read 10
        ("3 100", "3.0 100", 1, "vertex count"),  # a count is %u: no decimal point
        ("3 100 100", "3 -100 100", 1, "image width"),  # negative image size
        ("3 100 100", "3 100 100.5", 1, "image height"),
        ("2 NW 14", "2 NW 1e-320", 3, "subnormal"),  # subnormal cost
        ("2 NW 14", "2 NW 1e308", 3, "out of range"),  # overflows path sums
        ("2 NW 14", "2 NW " + "9" * 400, 3, "out of range"),
        ("1 E 10", "1 E 0.0000001", 2, "out of range"),
        ("0 10 10 2", "0 10 1e300 2", 2, "y_px"),
        ("0 10 10 2", "0 10\u00a010 2", 2, "x_px"),  # Unicode whitespace is not a separator
        ("0.1 0 0", "0.1 0 0x10", 1, "offset_y"),
        ("0.1 0 0", "0 0 0", 1, "resolution"),
    ],
)
def test_reader_rejects_what_the_reference_reader_rejects(tmp_path, old, new, line, what):
    """Each malformed token raises MapError naming the file, the line and the field."""
    p = tmp_path / "bad.graph"
    assert old in GOOD
    p.write_text(GOOD.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(MapError) as info:
        load_graph(p)
    msg = str(info.value)
    assert str(p) in msg and f"line {line}:" in msg and what in msg, msg


def test_huge_vertex_count_is_checked_against_the_file_before_allocating(tmp_path):
    """N = 2^32 - 1 in a 36-token file: an immediate MapError, no MemoryError."""
    p = tmp_path / "huge.graph"
    p.write_text(GOOD.replace("3 100", "4294967295 100", 1))
    with pytest.raises(MapError, match=r"line 1: header: .*at most 7 vertex blocks fit"):
        load_graph(p)


def test_counts_beyond_uint32_are_rejected(tmp_path):
    p = tmp_path / "big.graph"
    p.write_text(GOOD.replace("1 E 10", "4294967296 E 10", 1))
    with pytest.raises(
        MapError,
        match=re.escape("line 2: vertex 0: the id of neighbour 1 of 2 must be in [0, 4294967295]"),
    ):
        load_graph(p)


@pytest.mark.parametrize("token", ["1_0", "١٢", "0x10", "nan", "1e400"])
def test_initial_poses_take_ascii_decimals_only(tmp_path, token):
    p = tmp_path / "initial_poses.txt"
    p.write_text(f"# poses\nmymap_1: [{token}, 2.5]\n", encoding="utf-8")
    with pytest.raises(MapError, match=rf"line 2: entry 'mymap_1': bad number '{token}'"):
        read_initial_poses(p, "mymap_1")


def test_real_maps_still_load():
    g = load_graph(patrolling_sim_map("cumberland"))
    assert (g.n_vertices, g.n_edges, g.meta["width_px"]) == (40, 44, 688)


def test_builtin_maps_round_trip_through_the_strict_reader(tmp_path):
    """The writer's output (fractional costs included) is accepted by the reader."""
    for name in ("office", "random_geometric"):
        g = builtin_map(name)
        save_graph(g, tmp_path / f"{name}.graph")
        h = load_graph(tmp_path / f"{name}.graph")
        assert np.allclose(h.cost[np.isfinite(h.cost)], g.cost[np.isfinite(g.cost)])


def test_graph_with_absurd_costs_is_a_map_error():
    """An edge of 1e300 m (networkx input) gives MapError, not a RuntimeError later."""
    G = nx.Graph()
    G.add_node(0, pos=(0.0, 0.0))
    G.add_node(1, pos=(1.0, 0.0))
    G.add_node(2, pos=(2.0, 0.0))
    G.add_edge(0, 1, length=1e300)
    G.add_edge(1, 2, length=1.0)
    with pytest.raises(MapError, match="edge 0-1 cost"):
        from_networkx(G)
    G.edges[0, 1]["length"] = "5"  # a string is not a length
    with pytest.raises(MapError, match="length must be positive and finite"):
        from_networkx(G)


# ---- config values -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "field, value, must",
    [
        ("robot_noise", "01", "a list or tuple"),
        ("robot_noise", {0: 0.1, 1: 0.2}, "a list or tuple"),
        ("robot_noise", [0.1, "0.2"], "robot_noise[1]"),
        ("start_vertices", "01", "a list or tuple"),
        ("anomalies", {3: 1}, "a list or tuple"),
        ("anomalies", {3, 4}, "a list or tuple"),
        ("comm_range", 1e200, "(0, 1e+06]"),
        ("comm_range", True, "a number"),
        ("idleness_scale", 1e-200, "[0.001, 1e+09]"),
        ("comm_timeout", 1e-300, f"[{MIN_REPEAT_TIME:g}, "),
        ("interference_cooldown", 1e-9, f"[{MIN_REPEAT_TIME:g}, "),
        ("anomaly_on_time", 1e-9, "or 0"),
        ("duration", 10**400, "a number"),
        ("duration", float("nan"), "a number"),
        ("speed", "1", "a number"),
        ("n_robots", 3.0, "an integer"),
        ("n_robots", True, "an integer"),
        ("n_robots", 10**6, "[1, 1024]"),
        ("visit_on_pass", 1, "True or False"),
        ("action_mode", ["any"], "one of"),
    ],
)
def test_config_rejects_with_field_and_valid_range(field, value, must):
    with pytest.raises(ConfigError) as info:
        PatrolConfig(**{"n_robots": 2, field: value})
    msg = str(info.value)
    assert f"PatrolConfig.{field}" in msg and must in msg, msg


def test_intermittent_off_time_needs_the_minimum():
    with pytest.raises(ConfigError, match=r"anomaly_off_time = 1e-09: must be a number in \[0.001"):
        PatrolConfig(anomaly_on_time=5.0, anomaly_off_time=1e-9)


def test_duration_over_period_is_bounded():
    """At most MAX_REPEATS repeats per episode: the message gives the smallest period."""
    with pytest.raises(
        ConfigError,
        match=r"comm_timeout = 0.001 with duration = 3600.0: .*"
        r"use comm_timeout >= 0.0036 s",
    ):
        PatrolConfig(comm_timeout=1e-3, duration=3600.0)
    PatrolConfig(comm_timeout=0.0036, duration=3600.0)
    PatrolConfig(interference_mode="none", interference_cooldown=1e-3, duration=3600.0)


def test_error_types_keep_their_bases():
    """ConfigError is a ValueError, UnknownOptionError a TypeError (callers catch those)."""
    assert issubclass(ConfigError, ValueError) and issubclass(UnknownOptionError, TypeError)
    with pytest.raises(ConfigError, match="mapping"):
        PatrolConfig.from_dict([("noise", 0.1)])
    with pytest.raises(ConfigError, match="JSON"):
        PatrolConfig.from_json("{noise: 0.1")


def test_numpy_scalars_and_arrays_are_taken_as_their_values():
    c = PatrolConfig(
        n_robots=np.int64(3),
        noise=np.float64(0.25),
        start_vertices=np.array([0, 1, 2]),
        robot_noise=np.array([0.0, 0.1, 0.2]),
    )
    assert (c.n_robots, c.noise, c.start_vertices, c.robot_noise) == (
        3,
        0.25,
        (0, 1, 2),
        (0.0, 0.1, 0.2),
    )
    assert type(c.n_robots) is int and type(c.noise) is float
    assert PatrolConfig.from_json(c.to_json()) == c


def test_smallest_repeat_times_finish_an_episode():
    """comm_timeout, interference_cooldown and on/off times at the documented minimum: the
    episode (robots start together, in range) ends."""
    env = patrol_env.make(
        line_graph([1.0, 1.0, 1.0]),
        n_robots=2,
        start_vertices=(0, 1),
        duration=5.0,
        comm_timeout=MIN_REPEAT_TIME,
        interference_cooldown=MIN_REPEAT_TIME,
        anomaly_on_time=MIN_REPEAT_TIME,
        anomaly_off_time=MIN_REPEAT_TIME,
        anomalies=(3,),
    )
    s = patrol_env.rollout(env, baselines.make("RAND"), seed=0)
    # the map is 3 m long, so the pair is always within the 5 m range: one exchange every
    # 1e-3 s at t = 0, 0.001, ..., 4.999
    assert s["time"] == 5.0 and s["exchanges"] == 5000


def test_more_robots_than_vertices_needs_explicit_starts():
    """The default start rule cannot spread 5 robots over 4 vertices: a ConfigError that says
    what to do; explicit (shared) start vertices are accepted."""
    g = line_graph([1.0, 1.0, 1.0])
    with pytest.raises(ConfigError, match=r"n_robots = 5: .*only 4 vertices.*start_vertices"):
        patrol_env.make(g, n_robots=5)
    env = patrol_env.make(g, n_robots=5, start_vertices=(0, 0, 1, 2, 3))
    env.reset(seed=0)


# ---- env.step actions --------------------------------------------------------------------------
def _env(**kw):
    env = patrol_env.make(
        line_graph([5.0, 5.0, 5.0]),
        n_robots=2,
        start_vertices=(1, 2),
        interference_mode="none",
        **kw,
    )
    env.reset(seed=0)
    return env


def _state(env):
    sim = env.unwrapped.sim
    return (sim.now, tuple(sim.vertex), tuple(sim.goal), tuple(sim.pending), sim.invalid_actions)


@pytest.mark.parametrize(
    "bad",
    [
        2.7,
        2.0,
        "3",
        True,
        b"1",
        None,
        math.inf,
        [1],
        1 + 0j,
        np.float64(2.0),
        np.bool_(True),
        np.array([2]),
        np.array(2.0),
    ],
)
@pytest.mark.parametrize("mode", ["raise", "keep"])
def test_non_integer_actions_raise_and_change_nothing(bad, mode):
    """robot_0 valid, robot_1 not an integer: ActionError naming robot_1, nothing applied, and a
    retry with other actions is honoured (in both invalid_action modes)."""
    env = _env(invalid_action=mode)
    before = _state(env)
    with pytest.raises(ActionError, match=r"robot_1 at t=0.000: action .* is not an integer"):
        env.step({"robot_0": 0, "robot_1": bad})
    assert _state(env) == before
    _, _, _, _, infos = env.step({"robot_0": 2, "robot_1": 3})
    assert (infos["robot_0"]["goal"], infos["robot_1"]["goal"]) == (2, 3)


def test_invalid_integer_rejects_the_whole_step():
    """The old bug: robot_0's goal was applied before robot_1's action failed."""
    env = _env(invalid_action="raise")
    before = _state(env)
    with pytest.raises(ActionError, match=re.escape('invalid_action="keep"')):
        env.step({"robot_0": 0, "robot_1": 0})  # 0 is not a neighbour of vertex 2
    assert _state(env) == before
    _, _, _, _, infos = env.step({"robot_0": 2, "robot_1": 1})
    assert (infos["robot_0"]["goal"], infos["robot_1"]["goal"]) == (2, 1)


def test_numpy_integers_and_0d_arrays_are_actions():
    a, b = _env(), _env()
    _, _, _, _, ia = a.step({"robot_0": 0, "robot_1": 3})
    _, _, _, _, ib = b.step({"robot_0": np.int64(0), "robot_1": np.array(3, dtype=np.uint8)})
    assert _state(a) == _state(b) and ia["robot_1"]["goal"] == ib["robot_1"]["goal"] == 3


def test_unknown_agent_keys_raise():
    env = _env()
    before = _state(env)
    with pytest.raises(ActionError, match=r"unknown agent\(s\) \['robot_7'\]"):
        env.step({"robot_0": 0, "robot_1": 3, "robot_7": 1})
    with pytest.raises(ActionError, match="needs a dict"):
        env.step([0, 3])
    assert _state(env) == before


def test_keep_mode_replaces_invalid_integers_only():
    env = _env(invalid_action="keep")
    _, _, _, _, infos = env.step({"robot_0": 10**30, "robot_1": -1})
    assert (infos["robot_0"]["goal"], infos["robot_1"]["goal"]) == (0, 1)
    assert infos["robot_0"]["invalid_actions"] == 2


# ---- map names ---------------------------------------------------------------------------------
@pytest.fixture
def map_folder(tmp_path, monkeypatch):
    folder = tmp_path / "maps"
    folder.mkdir()
    save_graph(builtin_map("ring", n=6), folder / "hexring.graph")
    save_graph(builtin_map("corridor", n=3), folder / "office.graph")  # shadowed by the built-in
    (folder / "hexring.yaml").write_text("image: hexring.pgm\n")
    monkeypatch.setenv("PATROL_ENV_MAPS", str(folder))
    return folder


def test_names_resolve_on_the_search_path(map_folder):
    g = resolve_map("hexring")
    assert g.n_vertices == 6 and g.meta["source"] == str(map_folder / "hexring.graph")
    assert patrol_env.make("hexring", n_robots=2).graph.n_vertices == 6
    assert resolve_map("hexring.graph").n_vertices == 6
    assert resolve_map("office").meta["builtin"] == "office"  # built-in names keep priority


def test_default_folder_is_the_packaged_maps_not_the_working_folder(tmp_path, monkeypatch):
    """Without PATROL_ENV_MAPS a name is looked up in the packaged maps only: a ``../shared``
    beside the working folder is not searched."""
    from patrol_env.maps import PACKAGED_MAP_DIR

    work = tmp_path / "project"
    shared = tmp_path / "shared" / "maps" / "patrolling_sim"
    work.mkdir()
    shared.mkdir(parents=True)
    save_graph(builtin_map("ring", n=5), shared / "pentagon.graph")
    monkeypatch.delenv("PATROL_ENV_MAPS", raising=False)
    monkeypatch.chdir(work)
    with pytest.raises(MapError, match="pentagon"):
        resolve_map("pentagon")
    assert resolve_map("cumberland").meta["source"] == str(PACKAGED_MAP_DIR / "cumberland.graph")


def test_near_misses_get_suggestions(map_folder):
    with pytest.raises(MapError, match=r"did you mean 'hexring' or 'ring'\?"):
        resolve_map("hexrng")
    with pytest.raises(MapError, match=r"did you mean 'office'\?"):
        resolve_map("ofice")


def test_yaml_points_to_the_graph_beside_it(map_folder):
    with pytest.raises(
        MapError,
        match=r"\.yaml\), not a patrol graph; give the \.graph file "
        r"beside it: .*hexring\.graph'$",
    ):
        resolve_map(str(map_folder / "hexring.yaml"))


def test_cli_info_finds_a_name_and_reports_a_typo(map_folder, capsys):
    assert cli_main(["info", "hexring"]) == 0
    assert "vertices       6" in capsys.readouterr().out
    assert cli_main(["info", "hexrin"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did you mean 'hexring'" in err[0]


def test_dynamic_anomaly_rates_are_bounded_by_the_change_budget():
    """A random anomaly rate whose expected changes exceed MAX_ANOMALY_CHANGES per episode is a
    ConfigError naming the field (such episodes would re-score every belief ~1e5+ times)."""
    from patrol_env.config import MAX_ANOMALY_CHANGES

    PatrolConfig(anomaly_move_rate=MAX_ANOMALY_CHANGES)  # 1e4 per hour over 3600 s: allowed
    with pytest.raises(ConfigError, match="anomaly_move_rate"):
        PatrolConfig(anomaly_move_rate=2 * MAX_ANOMALY_CHANGES)
    with pytest.raises(ConfigError, match="anomaly_schedule"):
        PatrolConfig(
            anomaly_schedule=[(1.0 + k, 0, k % 2) for k in range(int(MAX_ANOMALY_CHANGES) + 1)]
        )


@pytest.mark.parametrize("bad", [[2.7, 1], [True, 0], 5, ["1", "2"]])
@pytest.mark.parametrize("option", ["start_vertices", "anomalies"])
def test_reset_vertex_options_are_integers_not_coerced(option, bad):
    """A reset option's vertex ids are integers: 2.7 is refused, not read as vertex 2."""
    env = patrol_env.make("office", n_robots=2)
    env.reset(seed=0)
    before = env.unwrapped.sim.start_vertices
    with pytest.raises(ValueError, match=f"reset option {option}="):
        env.reset(seed=1, options={option: bad})
    assert env.unwrapped.sim.start_vertices == before
    obs, _ = env.reset(seed=1, options={option: [np.int64(3), 1]})  # numpy integers are ids
    assert obs
