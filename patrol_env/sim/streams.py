"""Named random streams of the episode generator, one per optional mechanism.

A mechanism that draws (robot failures, message and exchange loss) takes its own child of the
episode generator, made from the generator's seed sequence with a fixed spawn key per mechanism
(``SeedSequence(entropy, spawn_key=parent_key + (key,))``).  Unlike ``Generator.spawn``, whose
children are numbered in the order they are asked for, the stream a mechanism gets does not
depend on which other mechanisms are on, and making it draws nothing from the episode
generator, so turning a mechanism on or off changes no other draw (docs/model.md, "Robot
failures" and "Message loss and radio models").
"""

from __future__ import annotations

import numpy as np

#: the fixed spawn keys, far above the children ``Generator.spawn`` numbers from 0 (stalls)
FAILURES = 1 << 20
EXCHANGES = FAILURES + 1
MESSAGES = FAILURES + 2
KNOWLEDGE = FAILURES + 3  # the honest observation's message draws (sim/knowledge.py)


def child_stream(rng: np.random.Generator, key: int) -> np.random.Generator:
    """The child generator of ``rng`` with spawn key ``key`` (same bit generator type)."""
    seq = rng.bit_generator.seed_seq
    if not isinstance(seq, np.random.SeedSequence):
        raise TypeError(
            "the episode generator must be seeded from a numpy SeedSequence "
            f"(np.random.default_rng(seed)); got a bit generator seeded by {type(seq).__name__}"
        )
    child = np.random.SeedSequence(
        seq.entropy, spawn_key=(*seq.spawn_key, key), pool_size=seq.pool_size
    )
    return np.random.Generator(type(rng.bit_generator)(child))
