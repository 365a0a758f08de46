"""MAPPO across maps and fault conditions (agents/mappo_envs.py, agents/mappo.py): the
rotation, the per-map critics, saving and loading, the checks of a bad map or variant."""

from __future__ import annotations

import importlib.util
import json
import multiprocessing

import numpy as np
import pytest

if importlib.util.find_spec("torchrl") is None or importlib.util.find_spec("sb3_contrib") is None:
    pytest.skip(
        "torchrl / sb3-contrib not installed (pip install 'patrol_env[marl,rl]')",
        allow_module_level=True,
    )


@pytest.fixture
def mappo():
    """agents.mappo with torchrl imported (torchrl sets the start method to "spawn")."""
    before = multiprocessing.get_start_method(allow_none=True)
    import patrol_env.integrations.torchrl  # noqa: F401
    from agents import mappo as mod

    yield mod
    multiprocessing.set_start_method(before, force=True)


def small(mod, **kw):
    base = dict(
        map="ring",
        n_robots=3,
        env_options={"duration": 120.0, "message_channel": "agent_loop"},
        obs="graph",
        num_envs=2,
        steps=24,
        epochs=1,
        minibatch=16,
        hidden=8,
        rounds=1,
        critic_hidden=16,
        minutes=None,
        max_frames=2 * 2 * 24,
        seed=1,
    )
    base.update(kw)
    return mod.MappoConfig(**base)


TWO_MAPS = (
    {"map": "ring", "n_robots": 3, "weight": 2},
    {"map": "corridor", "n_robots": 2, "env_options": {"duration": 90.0}},
)
TWO_VARIANTS = ({}, {"message_loss": 0.5, "exchange_loss": 0.5})


def test_rotation_and_the_envs_options(mappo):
    from agents.mappo_envs import rotation, train_envs

    cfg = small(mappo, maps=TWO_MAPS, variants=TWO_VARIANTS, reward_interval_weight=0.5)
    envs = train_envs(cfg)
    assert [(e.m, e.v, e.map, e.n_robots) for e in envs] == [
        (0, 0, "ring", 3),
        (0, 1, "ring", 3),
        (1, 0, "corridor", 2),
        (1, 1, "corridor", 2),
    ]
    # the config's options, then the entry's, then the variant's
    ch = {"message_channel": "agent_loop"}
    loss = {"message_loss": 0.5, "exchange_loss": 0.5}
    assert envs[0].options == {"duration": 120.0, **ch}
    assert envs[1].options == {"duration": 120.0, **ch, **loss}
    assert envs[3].options == {"duration": 90.0, **ch, **loss}
    # ring (weight 2): each variant twice in a row; corridor once each
    assert rotation(cfg) == [0, 0, 1, 1, 2, 3]
    one = small(mappo)
    assert rotation(one) == [0] and len(train_envs(one)) == 1
    assert train_envs(one)[0].options == {"duration": 120.0, **ch}


def test_the_config_round_trips_through_json(mappo):
    cfg = small(
        mappo,
        maps=[["ring", 3, 2], {"map": "corridor", "n_robots": 2}],
        variants=[{"failures": ((30.0, 1),)}],
    )
    assert cfg.maps[0] == {"map": "ring", "n_robots": 3, "weight": 2, "env_options": {}}
    assert cfg.variants == ({"failures": [[30.0, 1]]},)  # JSON data: tuples become lists
    again = mappo.MappoConfig(**json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg


@pytest.mark.parametrize(
    "kw, match",
    [
        (
            {"maps": [{"map": "ring", "n_robots": 3}, {"map": "nowhere", "n_robots": 2}]},
            r"maps\[1\]\.map",
        ),
        ({"maps": [{"map": "ring", "n_robots": 0}]}, r"maps\[0\]\.n_robots"),
        ({"maps": [{"map": "ring", "n_robots": 3, "weight": 0}]}, r"maps\[0\]\.weight"),
        ({"maps": [{"map": "ring", "n_robots": 3, "colour": 1}]}, r"maps\[0\]: unknown keys"),
        (
            {"maps": [{"map": "ring", "n_robots": 3, "env_options": {"n_robots": 4}}]},
            r"maps\[0\]\.env_options: 'n_robots'",
        ),
        ({"maps": [{"map": "corridor", "n_robots": 2}]}, "no entry for map='ring'"),
        ({"maps": [["ring", 3], ["ring", 3]]}, "appears twice"),
        ({"maps": []}, "empty"),
        ({"maps": "ring"}, "not a list"),
        ({"maps": [["ring", 3]], "obs": "flat"}, "graph actor"),
        ({"maps": [["ring", 3], ["corridor", 2]], "max_vertices": 15}, r"maps\[0\]\.map"),
        ({"variants": [{}, {"mesage_loss": 0.5}]}, r"variants\[1\]: 'mesage_loss'"),
        ({"variants": [{"obs_mode": "flat"}]}, r"variants\[0\]: 'obs_mode'"),
        ({"variants": {"message_loss": 0.5}}, "not a list"),
        ({"variants": []}, "empty"),
        (
            {"env_options": {"message_channel": "global"}, "variants": [{}, {"message_loss": 0.5}]},
            r"map='ring' with variants\[1\]: .*message_loss",
        ),
        (
            {"maps": [["ring", 3], ["corridor", 2, 1]], "variants": [{"failures": [[10.0, 2]]}]},
            r"maps\[1\] with variants\[0\]",
        ),
    ],
)
def test_a_bad_map_or_variant_is_a_value_error_naming_it(mappo, kw, match):
    with pytest.raises(ValueError, match=match):
        small(mappo, **kw)


def _without_timing(rows):
    drop = ("seconds", "frames_per_s", "collect_s", "update_s")
    return [{k: v for k, v in r.items() if k not in drop} for r in rows]


def test_one_map_given_as_a_list_trains_as_the_plain_config(mappo, tmp_path):
    """A single map and no variants (or one empty variant) is the single-map run: same log
    rows, same weights, no env label, one plain critic."""
    import torch

    plain = mappo.train_mappo(small(mappo), tmp_path / "a")
    listed = mappo.train_mappo(
        small(mappo, maps=[{"map": "ring", "n_robots": 3}], variants=[{}]), tmp_path / "b"
    )
    assert _without_timing(plain["rows"]) == _without_timing(listed["rows"])
    assert "env" not in plain["rows"][0]
    for a, b in ((plain["actor"], listed["actor"]), (plain["critic"], listed["critic"])):
        sa, sb = a.state_dict(), b.state_dict()
        assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not isinstance(plain["critic"], torch.nn.ModuleList)
    saved = json.loads((tmp_path / "a" / "mappo_config.json").read_text())
    assert saved["maps"] is None and saved["variants"] is None


def test_training_across_two_maps_and_two_variants(mappo, tmp_path):
    import torch

    import agents

    cycle = 6  # rotation [0, 0, 1, 1, 2, 3]
    cfg = small(
        mappo,
        maps=TWO_MAPS,
        variants=TWO_VARIANTS,
        reward_interval_weight=0.5,
        max_frames=cycle * 2 * 24,
    )
    env0 = mappo.make_env(cfg)
    torch.manual_seed(0)
    actor, _ = mappo.build_nets(cfg, env0)
    env0.close()
    a0 = {k: v.clone() for k, v in actor.state_dict().items()}
    res = mappo.train_mappo(cfg, tmp_path, actor=actor)
    labels = [r["env"] for r in res["rows"]]
    assert labels == ["ring/3/v0"] * 2 + ["ring/3/v1"] * 2 + ["corridor/2/v0", "corridor/2/v1"]
    assert any(not torch.equal(a0[k], v) for k, v in actor.state_dict().items())
    critics = res["critic"]
    assert isinstance(critics, torch.nn.ModuleList) and len(critics) == 2
    # each critic reads its map's state and the variant's one-hot
    for c, (m, n) in zip(critics, (("ring", 3), ("corridor", 2))):
        env = mappo.make_env(mappo.dataclasses.replace(cfg, map=m, n_robots=n))
        assert c.net[0].in_features == env.batch.state_size + 2
        env.close()
    # saved: the config with its maps, the critics; loads as the same actor
    mappo.save_model(cfg, actor, tmp_path)
    meta = json.loads((tmp_path / "env_config.json").read_text())
    assert [e["map"] for e in meta["mappo"]["maps"]] == ["ring", "corridor"]
    assert meta["mappo"]["variants"] == [dict(v) for v in TWO_VARIANTS]
    assert meta["patrol_config"]["map"] == "ring" and meta["patrol_config"]["n_robots"] == 3
    assert meta["patrol_config"]["message_loss"] == 0.0  # the model's env is fault-free
    saved = torch.load(tmp_path / "mappo.pt", weights_only=True)
    assert any(k.startswith("1.") for k in saved["critic"])
    loaded = mappo.actor_from_model(tmp_path)
    sa, sb = actor.state_dict(), loaded.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    # the model acts on a map it did not train on (the actor has no per-map parameter)
    policy = agents.load_policy("ppo", tmp_path, name="general")
    assert policy is not None
    out = mappo.evaluate_actor(
        loaded, "grid", [0], n_robots=3, duration=60.0, obs_mode="graph", max_vertices=25
    )
    assert np.isfinite(out[0]["time_avg_idleness"])


def test_a_saved_map_path_is_found_beside_the_model(mappo, tmp_path):
    """A generated training map saved inside the model's folder is stored by its relative
    path and found again when the model is read from elsewhere."""
    from patrol_env.maps import builtin_map
    from patrol_env.maps.patrolling_sim import save_graph

    (tmp_path / "maps").mkdir()
    path = tmp_path / "maps" / "rg.graph"
    save_graph(builtin_map("random_geometric", n=12, seed=3, size=20.0), path)
    cfg = small(mappo, maps=[["ring", 3], [str(path), 3]], max_frames=None, minutes=1.0)
    saved = {**cfg.to_dict(), "maps": [{**e, "map": e["map"]} for e in cfg.maps]}
    saved["maps"][1]["map"] = "maps/rg.graph"
    again = mappo.MappoConfig(**mappo.saved_mappo_config(saved, tmp_path))
    assert again.maps[1]["map"] == str(path)


def test_the_command_line_reads_maps_and_variants(mappo, tmp_path):
    maps = [{"map": "ring", "n_robots": 3, "weight": 2}, ["corridor", 2]]
    (tmp_path / "v.json").write_text(json.dumps([{}, {"message_loss": 0.5}]))
    args = ["--map", "ring", "--robots", "3", "--fidelity", "ros"]
    a = mappo.parser().parse_args(
        [*args, "--maps", json.dumps(maps), "--variants", "@" + str(tmp_path / "v.json")]
    )
    cfg = mappo.config_from_args(a)
    assert [(e["map"], e["n_robots"], e["weight"]) for e in cfg.maps] == [
        ("ring", 3, 2),
        ("corridor", 2, 1),
    ]
    assert cfg.variants == ({}, {"message_loss": 0.5})
    with pytest.raises(SystemExit):
        mappo.parser().parse_args([*args, "--maps", "[{not json"])


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"env_options": {"reward_interval_weight": 0.5}}, r"map='ring': env option"),
        (
            {"variants": [{}, {"noise": 0.1, "reward_interval_weight": 0.2}]},
            r"map='ring' with variants\[1\]: env option",
        ),
        (
            {
                "maps": [
                    {"map": "ring", "n_robots": 3, "env_options": {"reward_interval_weight": 1}}
                ]
            },
            r"maps\[0\]: env option",
        ),
    ],
)
def test_the_average_idleness_term_is_not_paid_twice(mappo, kw, match):
    """IntervalBonus (reward_interval_weight of the config) and the env's own interval term
    (the env option) pay the same term: a config with both is refused, one alone is not."""
    with pytest.raises(ValueError, match=match + ".*both pay the average-idleness term"):
        small(mappo, reward_interval_weight=0.55, **kw)
    small(mappo, **kw)  # the env's term alone
    small(mappo, reward_interval_weight=0.55)  # IntervalBonus alone


def test_the_torchrl_env_pays_the_f_term_by_hand(mappo):
    """Each step's team reward of the env MAPPO trains on is the idleness integral's change
    plus ``w`` times the pooled F-score's change, both read from the episodes' simulators."""
    import torch

    from agents.mappo_envs import train_envs
    from patrol_env.integrations.torchrl import GROUP

    w, s = 5.0, 100.0
    cfg = small(mappo, env_options={"duration": 300.0, "message_channel": "agent_loop"})
    cfg = mappo.dataclasses.replace(
        cfg, variants=({"noise": 0.2, "reward_f_weight": w},), num_envs=3
    )
    env = mappo.make_env(cfg, train_envs(cfg)[0])
    env.set_seed(4)
    td = env.reset()
    gen = torch.Generator().manual_seed(0)
    f_changed = 0
    for _ in range(150):
        r = td.get(GROUP)
        mask = r.get("action_mask").float()
        act = torch.multinomial(mask.reshape(-1, mask.shape[-1]), 1, generator=gen)
        r.set("action", act.reshape(mask.shape[:2]))
        envs = env.batch.envs
        sims = [e.sim for e in envs]
        f0 = [x.tracker.f_score for x in sims]
        i0 = [x.idleness_integral() for x in sims]
        step, td = env.step_and_maybe_reset(td)
        nxt = step.get("next")
        rew = nxt.get((GROUP, "reward"))[:, 0, 0].double().numpy()
        for k, x in enumerate(sims):
            if nxt.get("done")[k, 0]:
                continue  # that episode was reset in the step
            m = envs[k].n_vertices
            want = -(x.idleness_integral() - i0[k]) / (m * s**2) + w * (x.tracker.f_score - f0[k])
            assert rew[k] == pytest.approx(want, rel=1e-5, abs=1e-6)
            f_changed += x.tracker.f_score != f0[k]
    env.close()
    assert f_changed > 10  # the term was exercised


def test_the_f_term_from_the_command_line_trains_saves_and_loads(mappo, tmp_path):
    """``--reward-f-weight`` with two noise variants: the config carries the F term, one batch
    of each variant trains, and the saved model's env config holds the term."""
    import torch

    a = mappo.parser().parse_args(
        [
            "--map", "ring", "--robots", "3", "--duration", "120",
            "--reward-f-weight", "2.5", "--reward-interval-weight", "0.55",
            "--variants", json.dumps([{"noise": 0.0}, {"noise": 0.1}]),
        ]
    )  # fmt: skip
    cfg = mappo.config_from_args(a)
    assert cfg.env_options["reward_f_weight"] == 2.5
    assert cfg.variants == ({"noise": 0.0}, {"noise": 0.1})
    cfg = mappo.dataclasses.replace(
        cfg,
        env_options={**cfg.env_options, "message_channel": "agent_loop"},
        num_envs=2,
        steps=24,
        epochs=1,
        minibatch=16,
        hidden=8,
        rounds=1,
        critic_hidden=16,
        minutes=None,
        max_frames=2 * 2 * 24,
    )
    res = mappo.train_mappo(cfg, tmp_path)
    assert [r["env"] for r in res["rows"]] == ["ring/3/v0", "ring/3/v1"]
    mappo.save_model(cfg, res["actor"], tmp_path)
    meta = json.loads((tmp_path / "env_config.json").read_text())
    assert meta["patrol_config"]["reward_f_weight"] == 2.5
    assert meta["mappo"]["variants"] == [{"noise": 0.0}, {"noise": 0.1}]
    again = mappo.MappoConfig(**mappo.saved_mappo_config(meta["mappo"], tmp_path))
    assert again == cfg
    loaded = mappo.actor_from_model(tmp_path)
    sa, sb = res["actor"].state_dict(), loaded.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
