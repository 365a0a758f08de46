"""The named child streams of the episode generator (sim/streams.py)."""

import numpy as np

from patrol_env.sim.streams import EXCHANGES, FAILURES, MESSAGES, child_stream


def test_child_stream_is_the_fixed_key_child_and_leaves_the_parent_alone():
    rng = np.random.default_rng(7)
    twin = np.random.default_rng(7)
    a = child_stream(rng, FAILURES).random(4)
    expected = np.random.Generator(
        np.random.PCG64(np.random.SeedSequence(7, spawn_key=(FAILURES,)))
    ).random(4)
    assert np.array_equal(a, expected)
    # the parent's own draws and its spawn counter are untouched
    assert np.array_equal(rng.random(3), twin.random(3))
    assert np.array_equal(rng.spawn(1)[0].random(2), twin.spawn(1)[0].random(2))


def test_streams_do_not_depend_on_which_others_were_made():
    r1, r2 = np.random.default_rng(3), np.random.default_rng(3)
    child_stream(r1, EXCHANGES)
    r1.spawn(1)  # e.g. the stall stream
    assert np.array_equal(
        child_stream(r1, MESSAGES).random(5), child_stream(r2, MESSAGES).random(5)
    )
    assert not np.array_equal(
        child_stream(r2, EXCHANGES).random(5), child_stream(r2, MESSAGES).random(5)
    )
