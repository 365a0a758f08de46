"""Belief-aware patrol: HPCC with a perception term, and latent inhibition (docs/perception.md).

Both policies extend HPCC (:class:`~baselines.conscientious.HeuristicPathfinderCC`, docs/baselines.md) and
keep its information limits: a robot uses its OWN idleness (its own visits) and its OWN ternary
belief vector, read through :meth:`patrol_env.view.CoordinationView.own_belief` for the robot
being decided only (never another robot's beliefs, never the ground truth).  HPCC is the base
because (1) its goal utility ranges over every vertex of the graph, so a perception term can pull
a robot towards a distant vertex that needs a reading (a neighbour-only rule like CR sees only
the next vertex); (2) its two terms are dimensionless in [0, 1], so a weight has a scale-free
meaning; (3) like the beliefs it uses only the robot's own information.

Belief codes: -1 = 0 (anomaly-free), 0 = 1/2 (uncertain), +1 = 1 (anomalous).

Perception term (``weight`` w, PHPCC)
    At a re-plan of robot i at vertex c, HPCC's goal score of every vertex v becomes::

        score(v) = (Dmax - D(v)) / Dmax + I(v) / Imax  +  w * P_i(v)

    with ``P_i(v) = 1`` when robot i's belief at v is 1/2 (uncertain), or is 1 while the robot's
    own latest reading there was not positive (a positive belief received by exchange and not yet
    confirmed by its own sensor), else 0.  "Own latest reading" is what the robot's belief at v
    showed when it last stood at v (every arrival is a decision of this policy, taken right after
    the reading was fused): positive means the belief was 1 then.  With ``w = 0`` the score is
    HPCC's score plus 0.0, i.e. the same floats, and no random number is drawn: trajectories are
    identical to HPCC's (a test checks it).  Path and walk are HPCC's.

Latent inhibition (``li``, LIH / LIL / LIM; York, Madin, O'Dowd, Hunt 2024)
    At a re-plan, every vertex v != c that robot i's belief marks as anomaly-free (code -1) is a
    candidate goal only with probability ``1 - li_i``: one uniform draw per such vertex from the
    policy's generator ``self.rng`` (seeded per episode, :func:`baselines.base.policy_rng`),
    kept when ``draw < 1 - li_i``.  Uncertain and positive vertices are always candidates.  The
    goal is the argmax of the (perception-weighted) HPCC score over the candidates; when no
    vertex other than c is a candidate, every vertex is (plain HPCC).  Draws happen only for
    ``0 < li_i < 1`` (``li = 0`` never inhibits and ``li = 1`` always does, both without
    drawing), so ``li = 0`` reduces exactly to HPCC.  ``li`` is one number for the team or a
    sequence of one number per robot (heterogeneous teams); ``low_li`` / ``n_low`` give robots
    ``0 .. n_low - 1`` the value ``low_li`` instead (e.g. one curious robot in a cautious team).

Registered variants (all share the parameters; only the defaults differ):

=========  ===============================================================================
PHPCC      ``weight = 1.0``, ``li = 0`` (perception term only)
LIH        ``weight = 0``, ``li = 0.9`` (homogeneous, high latent inhibition)
LIL        ``weight = 0``, ``li = 0.1`` (homogeneous, low latent inhibition)
LIM        ``weight = 0``, ``li = 0.9``, ``low_li = 0.1``, ``n_low = 1`` (one low-LI robot)
=========  ===============================================================================

The values 0.9 / 0.1 and w = 1 are round defaults, not tuned.  HPCC's own parameters
(``tie_break``, ``tie_rtol``, ``start_last_visit``) apply unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from baselines.conscientious import _COMMON_DEFAULTS, HeuristicPathfinderCC

_PERCEPTIVE_DEFAULTS: dict[str, Any] = {
    **_COMMON_DEFAULTS,
    # weight of the perception term (uncertain or unconfirmed-positive vertices); 0 = HPCC
    "weight": 1.0,
    # latent inhibition: one number for the team or one per robot, each in [0, 1]; 0 = none
    "li": 0.0,
    # robots 0 .. n_low-1 use low_li instead of li (None: no exception)
    "low_li": None,
    "n_low": 0,
}


def _unit(x: Any, what: str, name: str) -> float:
    if not (isinstance(x, (int, float)) and not isinstance(x, bool) and 0.0 <= x <= 1.0):
        raise ValueError(f"{name}: {what}={x!r}; must be a number in [0, 1]")
    return float(x)


class PerceptiveHPCC(HeuristicPathfinderCC):
    """HPCC plus a perception term and latent inhibition (see the module docstring).

    Parameters: ``weight`` (1.0), ``li`` (0.0, or a sequence of one value per robot),
    ``low_li`` (None), ``n_low`` (0), and HPCC's ``tie_break``, ``tie_rtol``,
    ``start_last_visit``.  ``inhibited`` counts, per robot, the anomaly-free vertices left out
    of the candidates; ``drawn`` the uniform draws made.
    """

    name = "PHPCC"
    #: no abandon handling of the reference (the reference has no perceptive agent): every
    #: goal is a neighbour
    action_mode = "neighbors"
    defaults: dict[str, Any] = dict(_PERCEPTIVE_DEFAULTS)
    per_robot = frozenset({"li"})

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        w = self.weight
        if not (
            isinstance(w, (int, float)) and not isinstance(w, bool) and math.isfinite(w) and w >= 0
        ):
            raise ValueError(f"{self.name}: weight={w!r}; must be a finite number >= 0")
        if isinstance(self.li, Sequence) and not isinstance(self.li, str):
            self._li_seq: tuple[float, ...] | None = tuple(
                _unit(x, "li entry", self.name) for x in self.li
            )
        else:
            self._li_seq = None
            _unit(self.li, "li", self.name)
        if self.low_li is not None:
            _unit(self.low_li, "low_li", self.name)
        if not (
            isinstance(self.n_low, int) and not isinstance(self.n_low, bool) and self.n_low >= 0
        ):
            raise ValueError(f"{self.name}: n_low={self.n_low!r}; must be an integer >= 0")

    def team_li(self, n: int) -> list[float]:
        """The latent inhibition of each of the n robots (ValueError when it cannot apply)."""
        if self._li_seq is not None:
            if len(self._li_seq) != n:
                raise ValueError(
                    f"{self.name}: li has {len(self._li_seq)} entries for a team "
                    f"of {n} robots (one per robot)"
                )
            out = list(self._li_seq)
        else:
            out = [float(self.li)] * n
        if self.low_li is not None:
            if self.n_low > n:
                raise ValueError(f"{self.name}: n_low={self.n_low} exceeds the team size {n}")
            out[: self.n_low] = [float(self.low_li)] * self.n_low
        return out

    def on_reset(self) -> None:
        super().on_reset()
        self._li = self.team_li(self.n)
        # belief code at v when robot i last stood there (2 = never): "own latest reading"
        self._seen = np.full((self.n, self.m), 2, dtype=np.int8)
        self._robot = -1
        self.inhibited = [0] * self.n
        self.drawn = [0] * self.n

    # -- the perception-aware parts -------------------------------------------------------------
    def perception_term(self, i: int) -> np.ndarray:
        """P_i(v) in {0, 1} for every vertex (module docstring), from robot i's own belief."""
        b = self.view.own_belief(i)
        return ((b == 0) | ((b == 1) & (self._seen[i] != 1))).astype(np.float64)

    def candidates(self, i: int, cur: int) -> np.ndarray | None:
        """Boolean mask of the candidate goals of robot i at ``cur`` under latent inhibition,
        or None when every vertex is a candidate (no inhibition, or nothing would be left)."""
        li = self._li[i]
        if li <= 0.0:
            return None
        free = self.view.own_belief(i) == -1
        free[cur] = False
        idx = np.flatnonzero(free)
        if idx.size == 0:
            return None
        keep = np.ones(self.m, dtype=bool)
        if li >= 1.0:
            keep[idx] = False
        else:
            draws = self.rng.random(idx.size)
            self.drawn[i] += int(idx.size)
            keep[idx[draws >= 1.0 - li]] = False
        keep[cur] = False
        if not keep.any():
            return None
        self.inhibited[i] += int(np.count_nonzero(~keep)) - 1
        return keep

    def goal_scores(self, cur: int, idleness: np.ndarray) -> np.ndarray:
        """HPCC's step-1 scores plus ``weight * P_i``, non-candidates at -inf (robot i is the
        one being decided; :meth:`decide` sets it)."""
        s = super().goal_scores(cur, idleness)
        i = self._robot
        if self.weight:
            s = s + self.weight * self.perception_term(i)
            s[cur] = 0.0
        keep = self.candidates(i, cur)
        if keep is not None:
            s[~keep] = -math.inf
        return s

    def decide(self, i: int) -> int:
        """Remember what the own reading at the current vertex showed, then HPCC's decision."""
        cur = self.view.vertex[i]
        self._seen[i, cur] = self.view.own_belief(i)[cur]
        self._robot = i
        return super().decide(i)


class LatentInhibitionHigh(PerceptiveHPCC):
    """LIH: a homogeneous team with latent inhibition ``li = 0.9`` (no perception term)."""

    name = "LIH"
    defaults: dict[str, Any] = {**_PERCEPTIVE_DEFAULTS, "weight": 0.0, "li": 0.9}


class LatentInhibitionLow(PerceptiveHPCC):
    """LIL: a homogeneous team with latent inhibition ``li = 0.1`` (no perception term)."""

    name = "LIL"
    defaults: dict[str, Any] = {**_PERCEPTIVE_DEFAULTS, "weight": 0.0, "li": 0.1}


class LatentInhibitionMixed(PerceptiveHPCC):
    """LIM: robot 0 with ``li = 0.1`` among robots with ``li = 0.9`` (no perception term)."""

    name = "LIM"
    defaults: dict[str, Any] = {
        **_PERCEPTIVE_DEFAULTS,
        "weight": 0.0,
        "li": 0.9,
        "low_li": 0.1,
        "n_low": 1,
    }


__all__ = ["LatentInhibitionHigh", "LatentInhibitionLow", "LatentInhibitionMixed", "PerceptiveHPCC"]
