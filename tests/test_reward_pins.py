"""The rewards of the parallel env, the batched env and the decision view, summed per seed, are
the numbers the code gave before the reward's parameters moved to ``cfg.env.reward`` (computed
on main at 72ab7bc by this file's helpers and pinned): one reward, whichever consumer reads it."""

from __future__ import annotations

import numpy as np
import pytest

import patrol_env
from tests.helpers import random_masked_actions

CASES = {
    "idleness": dict(n_robots=3, duration=600.0),
    "visit_f_bonus": dict(
        n_robots=3,
        duration=600.0,
        reward="visit",
        noise=0.1,
        reward_f_weight=2.0,
        reward_consensus_bonus=1.0,
        idleness_scale=50.0,
    ),
    "ros_graph": dict(
        fidelity="ros",
        n_robots=4,
        duration=400.0,
        obs_mode="graph",
        reward_f_weight=0.5,
        noise=0.05,
    ),
}

#: (case, consumer, seed) -> reward sums: per robot (parallel env), per episode (batch), per
#: episode (decision view, two episodes)
PINNED = {
    ("idleness", "par", 0): [-10.53575911019019, -10.53575911019019, -10.53575911019019],
    ("idleness", "par", 1): [-9.006397722968222, -9.006397722968222, -9.006397722968222],
    ("idleness", "batch", 0): [-30.337785249857834, -31.931447341304924],
    ("idleness", "batch", 1): [-32.74727028031282, -28.158604297533067],
    ("idleness", "view", 0): [-42.084456368721376, 2.454631769450992],
    ("idleness", "view", 1): [-35.22746142047948, 0.34782363348323386],
    ("visit_f_bonus", "par", 0): [91.21504061887109, 78.388109689251, 58.692867734081794],
    ("visit_f_bonus", "par", 1): [112.17975775044721, 77.69511083792055, 90.43963824816598],
    ("visit_f_bonus", "batch", 0): [158.05252561323604, 259.4027794926487],
    ("visit_f_bonus", "batch", 1): [231.81369733291353, 219.5471362228147],
    ("ros_graph", "par", 0): [
        -4.25397649476142,
        -4.25397649476142,
        -4.25397649476142,
        -4.25397649476142,
    ],
    ("ros_graph", "par", 1): [
        -4.427648384649136,
        -4.427648384649136,
        -4.427648384649136,
        -4.427648384649136,
    ],
}


def parallel_sums(opts, seed):
    """Each robot's summed reward over one episode of random masked actions."""
    env = patrol_env.make("office", **opts)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    tot = np.zeros(env.config.n_robots)
    while env.agents:
        acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
        obs, rew, *_ = env.step(acts)
        tot += [rew[a] for a in env.possible_agents]
    return tot.tolist()


def batch_sums(opts, seed):
    """Each of two batched episodes' summed team rewards, until the first one ends."""
    benv = patrol_env.make_batch("office", 2, autoreset_mode="disabled", **opts)
    obs, _ = benv.reset(seed=seed)
    rng = np.random.default_rng(seed)
    tot = np.zeros(2)
    while True:
        obs, rew, _, trunc, _ = benv.step(random_masked_actions(obs["action_mask"], rng))
        tot += rew.sum(axis=1)
        if trunc.any():
            return tot.tolist()


def view_sums(opts, seed):
    """The decision view's returned rewards summed over two episodes (average reward, the
    interval term and a time discount on)."""
    from agents.decision_env import PatrolDecisionEnv

    env = PatrolDecisionEnv(
        "office", average_reward=True, reward_interval_weight=1.0, time_gamma=0.999, **opts
    )
    out = []
    for ep in range(2):
        env.reset(seed=seed + ep)
        rng = np.random.default_rng(seed)
        total, done = 0.0, False
        while not done:
            _, r, term, trunc, _ = env.step(int(rng.choice(np.flatnonzero(env.action_masks()))))
            total += r
            done = term or trunc
        out.append(total)
    return out


CONSUMERS = {"par": parallel_sums, "batch": batch_sums, "view": view_sums}


@pytest.mark.parametrize("key", sorted(PINNED), ids=["-".join(map(str, k)) for k in sorted(PINNED)])
def test_reward_sums_are_the_pinned_ones(key):
    case, consumer, seed = key
    if consumer == "view":
        pytest.importorskip("gymnasium")
    assert CONSUMERS[consumer](CASES[case], seed) == PINNED[key]
