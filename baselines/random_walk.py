"""RAND: a uniformly random neighbour, the previous vertex included; no communication."""

from __future__ import annotations

from baselines.base import ScriptedPolicy


class RandomPolicy(ScriptedPolicy):
    """RAND (docs/baselines.md): each deciding robot picks a neighbour of its vertex uniformly at random."""

    name = "RAND"
    #: ``abandon`` (None: "reference" under the reference agent's loop): after an abandoned leg
    #: a random neighbour of the vertex left, redrawn while it is the abandoned goal
    #: (docs/baselines.md, "Abandoned legs as the reference handles them")
    defaults: dict = {"abandon": None}

    def decide(self, i: int) -> int:
        nb = self.graph.neighbors[self.view.vertex[i]]
        return int(nb[int(self.rng.integers(len(nb)))])
