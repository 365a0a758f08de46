"""Every model in ``examples/models`` loads and gives the same actions as before the observation
encoder (``patrol_env/encode/``) replaced the five observation writers.

The expected actions in ``tests/data/saved_model_actions.json`` are a regression pin, recorded
ONCE by running this file as a script with the code of main at commit 5a62635 (before the
encoder), from the repository root::

    mkdir -p /tmp/base && git archive 5a62635 | tar -x -C /tmp/base
    PYTHONPATH=/tmp/base python tests/test_saved_models.py --record \\
        tests/data/saved_model_actions.json

They are not computed from any rule of the code under test: they are what the models chose
on the fixed seeds below when the observations came from the old writers, so an encoder that
changes any observation entry a model reads changes some action.  ``mappo_cumberland_honest``, trained
after the encoder on the honest observation (``obs_knowledge="channels"``), was added with the
actions it chose with the code of the commit that added it (``drive`` below, the same way), and
so was ``mappo_general_honest`` (trained across maps and fault conditions, honest observation).  Do not re-record them to
make this test pass; re-record only when the observation layout changes on purpose (and then
bump ``patrol_env.encode.LAYOUT_VERSION``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "examples/models"
PINNED = Path(__file__).resolve().parent / "data/saved_model_actions.json"
#: the seeds and the (shortened) episode length of every recorded episode
SEEDS = (0, 7)
DURATION = 300.0


def model_names() -> list[str]:
    return sorted(p.name for p in MODELS.iterdir() if (p / "model.zip").is_file())


def drive(name: str, seed: int) -> list[list[int]]:
    """One episode of model ``name`` on its own saved config (``duration`` shortened): per
    step, the goals the policy gave the deciding robots, as [robot, goal, ...]."""
    import patrol_env
    from agents import load_policy
    from patrol_env.config import PatrolConfig

    folder = MODELS / name
    meta = json.loads((folder / "env_config.json").read_text())
    kind = "mappo" if meta.get("algorithm") == "MAPPO" else "ppo"
    policy = load_policy(kind, folder)
    cfg = PatrolConfig.from_dict(meta["patrol_config"]).replace(duration=DURATION)
    env = patrol_env.make(cfg.map, config=cfg)
    policy.reset(env, seed=seed)
    obs, infos = env.reset(seed=seed)
    steps = []
    while env.agents:
        actions = policy.act(obs, infos)
        row = []
        for agent in env.possible_agents:
            if agent in infos and infos[agent]["decision"]:
                row += [int(agent.split("_")[1]), int(actions[agent])]
        steps.append(row)
        obs, _, _, _, infos = env.step(actions)
    return steps


def record(path: Path) -> None:
    out = {name: {str(s): drive(name, s) for s in SEEDS} for name in model_names()}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, separators=(",", ":")) + "\n")


@pytest.mark.slow
@pytest.mark.parametrize("name", model_names())
def test_saved_model_gives_the_pinned_actions(name):
    pytest.importorskip("sb3_contrib", reason="the RL extras (patrol_env[rl]) are not installed")
    pinned = json.loads(PINNED.read_text())
    assert set(pinned) == set(model_names()), "a model was added or removed: record its actions"
    for seed in SEEDS:
        got = drive(name, seed)
        want = pinned[name][str(seed)]
        assert len(want) > 20  # the pin holds real episodes
        assert got == want, f"{name}, seed {seed}: first differing step " + str(
            next(i for i, (a, b) in enumerate(zip(got, want + [None])) if a != b)
        )


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] != "--record":
        sys.exit("usage: python tests/test_saved_models.py --record OUT.json")
    record(Path(sys.argv[2]))
