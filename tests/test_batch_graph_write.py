"""The batched env's whole-batch graph write (every episode on one map and team size) gives
the parallel env's graph observations exactly, the visit-statistics columns included."""

from __future__ import annotations

import numpy as np
import pytest

import patrol_env
from tests.test_batch import check_against_parallel, masked_random


@pytest.mark.parametrize("fidelity", ["graph", "ros"])
def test_whole_batch_graph_write_with_visit_stats_equals_the_parallel_env(fidelity):
    B, n = 4, 3
    opts = dict(
        n_robots=n, duration=200.0, fidelity=fidelity, obs_mode="graph", obs_visit_stats=True
    )
    benv = patrol_env.make_batch("office", B, autoreset_mode="disabled", **opts)
    pars = [patrol_env.make("office", **opts) for _ in range(B)]
    obs, _ = benv.reset(seed=3)
    for k in range(B):
        pars[k].reset(seed=benv.episode_seed(k, 0))
    assert benv._uniform()  # the whole-batch write serves every step below
    rng = np.random.default_rng(2)
    steps, revisits = 0, False
    while True:
        for k in range(B):
            check_against_parallel(pars, benv, obs, k, 0)
        revisits |= bool(obs["observation"]["nodes"][..., 6].any())
        acts = masked_random(rng, obs["action_mask"])
        obs, _, _, trunc, _ = benv.step(acts)
        for k in range(B):
            pars[k].step({a: int(acts[k, i]) for i, a in enumerate(pars[k].possible_agents)})
        steps += 1
        if trunc.any():
            break
    assert steps > 20 and revisits  # the visit-statistics columns were filled
