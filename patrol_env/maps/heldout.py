"""The held-out maps: where learned patrollers are evaluated on maps they never saw.

The split holds the packaged patrolling_sim maps that no shipped model in ``examples/models``
was trained or selected on (``tests/test_heldout.py`` reads every model's ``env_config.json``,
its warm-start model and the model it is a checkpoint of, and checks it), and generated maps
of 30-80 vertices from the built-in generators with fixed parameters and generator seeds.  It
is for evaluation only: no model is trained on it, and no checkpoint or setting is chosen on it
(docs/agents.md, "The held-out split").

The generated maps keep the density of the ``random_geometric`` map that models train on
(30 points in 40 m x 40 m): the square's side grows as the square root of the vertex count.
"""

from __future__ import annotations

import math

from patrol_env.maps.builtin import builtin_map
from patrol_env.maps.graph import PatrolGraph

#: packaged maps that no shipped model trained or was selected on (60 and 163 vertices); the
#: packaged ``grid.graph`` is left out: a model trained on the built-in ``grid`` of that name
HELDOUT_PACKAGED: tuple[str, ...] = ("DIAG_floor1", "broughton")


def _side(n: int) -> float:
    return round(40.0 * math.sqrt(n / 30.0), 1)


#: generated held-out maps: name -> (built-in generator, its parameters)
HELDOUT_GENERATED: dict[str, tuple[str, dict[str, float | int]]] = {
    "rg35": ("random_geometric", {"n": 35, "seed": 3501, "size": _side(35)}),
    "grid6x8": ("grid", {"rows": 6, "cols": 8, "spacing": 5.0}),
    "rg57": ("random_geometric", {"n": 57, "seed": 5701, "size": _side(57)}),
    "rg80": ("random_geometric", {"n": 80, "seed": 8001, "size": _side(80)}),
}

#: every held-out map's name, packaged first
HELDOUT_MAPS: tuple[str, ...] = (*HELDOUT_PACKAGED, *HELDOUT_GENERATED)


def heldout_map(name: str) -> str | PatrolGraph:
    """The map of held-out ``name``: a packaged map's name (``resolve_map`` finds it) or the
    generated :class:`PatrolGraph`.  ``ValueError`` for a name not in :data:`HELDOUT_MAPS`."""
    if name in HELDOUT_PACKAGED:
        return name
    if name not in HELDOUT_GENERATED:
        raise ValueError(f"{name!r} is not a held-out map; the split: {', '.join(HELDOUT_MAPS)}")
    gen, params = HELDOUT_GENERATED[name]
    return builtin_map(gen, **params)
