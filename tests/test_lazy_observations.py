"""The flat observations are made row by row when read, from a snapshot taken with the step:
whatever is read, in whatever order and however late, equals a from-scratch build
(``observe(i)``, ``action_mask(i)``) at that step."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import patrol_env


@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    n_robots=st.integers(1, 6),
    fidelity=st.sampled_from(["graph", "ros"]),
    action_mode=st.sampled_from(["neighbors", "any"]),
    noise=st.sampled_from([0.0, 0.2]),
    reads=st.randoms(use_true_random=False),
)
def test_lazy_rows_equal_a_from_scratch_build_at_every_step(
    seed, n_robots, fidelity, action_mode, noise, reads
):
    env = patrol_env.make(
        "office",
        n_robots=n_robots,
        fidelity=fidelity,
        action_mode=action_mode,
        noise=noise,
        duration=300.0,
    )
    u = env.unwrapped
    agents = list(u.possible_agents)
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)
    prev = None  # (obs, references, rows left unread) of the step before
    steps = 0
    while True:
        refs = {a: (u.observe(i), u.action_mask(i).copy()) for i, a in enumerate(agents)}
        # a drawn subset of the rows, in a drawn order; sometimes the whole dict at once
        if reads.random() < 0.25:
            got = dict(obs.items())
            order = agents
        else:
            order = reads.sample(agents, reads.randint(0, len(agents)))
            got = {a: obs[a] for a in order}
        for a in order:
            np.testing.assert_array_equal(got[a]["observation"], refs[a][0])
            np.testing.assert_array_equal(got[a]["action_mask"], refs[a][1])
            assert got[a]["observation"].dtype == np.float32
        if prev is not None:  # the rows of the step before, read only now
            p_obs, p_refs, p_left = prev
            for a in p_left:
                np.testing.assert_array_equal(p_obs[a]["observation"], p_refs[a][0])
                np.testing.assert_array_equal(p_obs[a]["action_mask"], p_refs[a][1])
        kept = {a: got[a]["observation"].copy() for a in order}
        prev = (obs, refs, [a for a in agents if a not in order])
        if not env.agents:
            break
        acts = {}
        for i, a in enumerate(agents):
            valid = np.flatnonzero(u.action_mask(i))
            acts[a] = int(valid[int(rng.integers(len(valid)))])
        obs, _, _, _, infos = env.step(acts)
        steps += 1
        for a, snapshot in kept.items():  # rows read before the step are not changed by it
            np.testing.assert_array_equal(prev[0][a]["observation"], snapshot)
    assert steps > 5


def test_a_mask_read_writes_no_row_and_the_row_read_later_is_its_steps():
    """Reading only the masks leaves the step's rows unwritten; an entry whose mask was read
    at its step gives, read after the next step, that step's observation."""
    env = patrol_env.make("office", n_robots=4, noise=0.2, duration=300.0)
    u = env.unwrapped
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    checked = 0
    while env.agents:
        refs = [u.observe(i) for i in range(4)]
        entries = [obs[a] for a in u.possible_agents]
        masks = [e["action_mask"] for e in entries]
        assert "observation" in entries[0] and entries[0]._rows._rows is None  # none written
        acts = {a: int(rng.choice(np.flatnonzero(m))) for a, m in zip(u.possible_agents, masks)}
        obs, *_ = env.step(acts)
        for e, ref in zip(entries, refs):
            np.testing.assert_array_equal(e["observation"], ref)
            assert set(e) == {"observation", "action_mask"}
        checked += 1
    assert checked > 10
