"""The baselines registry: matches the modules on disk, and every entry follows the protocol."""

from __future__ import annotations

from pathlib import Path

import pytest

import baselines
import patrol_env

ALGS = list(baselines.registered())


def test_registry_matches_disk():
    """Every algorithm module on disk is registered, and every registered module exists (base
    and delivery are shared helpers, auction_events DTAP's message timeline, cgg_reference and
    crand CGG's reference route: no algorithm)."""
    pkg = Path(baselines.__file__).parent
    helpers = {"__init__", "base", "delivery", "auction_events", "cgg_reference", "crand"}
    on_disk = {p.stem for p in pkg.glob("*.py")} - helpers
    registered = {spec.split(":")[0].split(".")[1] for spec in baselines.registered().values()}
    assert on_disk == registered
    assert (
        baselines.CLASSIC
        == ("RAND", "CR", "HCR", "HPCC", "CGG", "GBS", "SEBS", "CBLS", "DTAG", "DTAP")
        == tuple(baselines.ALGORITHMS)
    )
    assert baselines.PERCEPTIVE == ("PHPCC", "LIH", "LIL", "LIM")
    assert ALGS == list(baselines.CLASSIC + baselines.PERCEPTIVE)


@pytest.mark.parametrize("name", ALGS)
def test_entry_builds_with_its_name(name):
    """make(name) returns a ScriptedPolicy whose name is the registry key."""
    pol = baselines.make(name)
    assert isinstance(pol, baselines.ScriptedPolicy) and pol.name == name
    assert pol.action_mode in ("neighbors", "any")


@pytest.mark.parametrize("name", ALGS)
def test_unknown_parameter_is_rejected(name):
    """A misspelt algorithm parameter raises TypeError naming it."""
    with pytest.raises(TypeError, match="no_such_param"):
        baselines.make(name, no_such_param=1)


def test_unknown_algorithm_lists_the_names():
    """An unknown name is a ValueError listing the ten algorithms."""
    with pytest.raises(ValueError, match="RAND, CR, HCR"):
        baselines.make("XYZ")


@pytest.mark.parametrize("name", ALGS)
def test_deterministic_and_covers_office(name):
    """Same seed -> identical summary; a 1200 s office episode with 4 robots visits every vertex
    (3600 s for RAND: a random walk covers the office in 1200 s for only 8 of seeds 0-19, in
    3600 s for all of seeds 0-39)."""
    pol = baselines.make(name)
    runs = []
    for _ in range(2):
        env = patrol_env.make(
            "office",
            n_robots=4,
            noise=0.1,
            duration=3600.0 if name == "RAND" else 1200.0,
            action_mode=pol.action_mode,
        )
        s = patrol_env.rollout(env, baselines.make(name), seed=5)
        s.pop("wall_time")
        runs.append(s)
    assert runs[0] == runs[1]
    assert min(env.unwrapped.view.visit_count) >= 1


@pytest.mark.parametrize("name", ALGS)
def test_policy_never_reads_hidden_state(name, monkeypatch):
    """Policies run with the ground truth made unreadable through the view's sim, and the
    beliefs readable only as the row of the robot being decided (``view.own_belief(i)`` inside
    ``decide(i)``); the belief-aware policies must actually read their own row."""
    pol = baselines.make(name)
    env = patrol_env.make("office", n_robots=3, duration=300.0, action_mode=pol.action_mode)
    obs, infos = env.reset(seed=0)
    pol.reset(env, seed=0)
    sim = env.unwrapped.sim
    deciding = []
    rows_read = []

    class OwnRowOnly:
        def __getitem__(self, i):
            if not isinstance(i, int) or not deciding or i != deciding[-1]:
                raise AssertionError(f"{name} read beliefs[{i!r}] while deciding {deciding}")
            rows_read.append(i)
            return sim.beliefs[i]

    class Guard:
        def __getattr__(self, item):
            if item in ("truth", "tracker", "truth_target", "anomalies", "sensor"):
                raise AssertionError(f"{name} read sim.{item}")
            if item == "beliefs":
                return OwnRowOnly()
            return getattr(sim, item)

    decide = pol.decide

    def guarded_decide(i):
        deciding.append(i)
        try:
            return decide(i)
        finally:
            deciding.pop()

    monkeypatch.setattr(pol, "decide", guarded_decide)
    env.unwrapped.view._sim = Guard()
    while env.agents:
        obs, _, _, _, infos = env.step(pol.act(obs, infos))
    assert bool(rows_read) == (name in baselines.PERCEPTIVE)


# ---- the policy registry (patrol_env.policies) ---------------------------------------------------
def test_groups_expand_to_their_members_in_order():
    from patrol_env.policies import expand

    assert expand(["classic"]) == baselines.CLASSIC
    assert expand(["perceptive"]) == baselines.PERCEPTIVE
    assert expand(["ALL"]) == baselines.CLASSIC + baselines.PERCEPTIVE
    assert expand(["CR", "classic", "ppo:runs/x", "CR"]) == (
        ("CR",) + tuple(a for a in baselines.CLASSIC if a != "CR") + ("ppo:runs/x",)
    )


def test_resolve_policy_builds_names_and_follows_the_protocol():
    from patrol_env.policies import check_name, resolve_policy

    for name in ALGS:
        pol = resolve_policy(name)
        assert isinstance(pol, baselines.Policy) and pol.name == name
    with pytest.raises(ValueError, match="unknown learned-model kind 'dqn'"):
        resolve_policy("dqn:runs/x")
    with pytest.raises(ValueError, match="the groups classic"):
        check_name("CRR")
    check_name("ppo:anything")


def test_baselines_leave_learned_models_to_the_registry():
    """baselines.resolve_policy resolves names only (the package imports nothing above it)."""
    assert baselines.resolve_policy("CR").name == "CR"
    with pytest.raises(ValueError, match="patrol_env.policies.resolve_policy"):
        baselines.resolve_policy("ppo:runs/x")


def test_saved_model_resolves_through_the_registry():
    pytest.importorskip("sb3_contrib")
    from agents.policy import LearnedPolicy
    from patrol_env.policies import resolve_policy

    root = Path(__file__).resolve().parents[1]
    pol = resolve_policy(f"ppo:{root / 'examples' / 'models' / 'graph_ros'}")
    assert isinstance(pol, LearnedPolicy) and isinstance(pol, baselines.Policy)


def test_study_cli_accepts_the_classic_group():
    from patrol_env.study.cli import _algorithms

    assert _algorithms(["classic"]) == baselines.CLASSIC
    assert _algorithms(["all"]) == baselines.CLASSIC + baselines.PERCEPTIVE
