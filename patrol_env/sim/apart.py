"""The 2014 interference rule, ``interference_mode="until_apart"`` (PatrolSim's ``apart``).

The pair search (:meth:`ContactSearch.search_pair`) finds when a pair l < h comes within
``interference_distance`` (``INTF``) and, once inside, when it is farther apart again
(``APART``, :func:`~patrol_env.sim.motion.first_apart`); these handlers keep the count.  Robot h
counts one interference when it has a goal and comes within the distance of a lower-id robot,
and none again until it is clear of every lower-id robot or gets a new goal.  Nothing moves:
the 2014 agent waits in its own loop while move_base drives on (docs/model.md, "The
``ros_2014`` preset").  The pair search applies INTF and APART and calls :meth:`UntilApart.enter` and
:meth:`UntilApart.exit`; the part listens to ``decided`` (a new goal) and, under
``failure_mode="vanish"``, to ``failed`` (a robot out of the world is within no distance).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(eq=False)
class ApartState:
    """The 2014 rule's episode state: pairs (i < j) within the distance, per robot the number
    of lower-id robots within it, and whether its current leg has counted."""

    inside: list[list[bool]]
    near_lower: list[int]
    counted: list[bool]


class UntilApart:
    """Interference counts of the 2014 rule: its :class:`ApartState` is made at each reset
    (:meth:`start`; None when the rule is off)."""

    def __init__(self, config) -> None:
        self.on = config.interference.mode == "until_apart"  # count until apart, no stop
        self.n = config.n_robots
        self._vanish = config.faults.mode == "vanish"
        self.state: ApartState | None = None

    def handles(self) -> dict:
        return {}  # INTF and APART are the pair search's (sim/contacts.py)

    def listens(self) -> dict:
        """The signals it follows when the rule is on."""
        if not self.on:
            return {}
        out = {"decided": self.new_leg}
        if self._vanish:
            out["failed"] = self.forget
        return out

    def start(self, robots, failures) -> None:
        """A new episode: no pair within the distance; the failures' state (who works)."""
        self.rob = robots
        self._alive = failures.alive
        n = self.n
        self.state = (
            ApartState([[False] * n for _ in range(n)], [0] * n, [False] * n) if self.on else None
        )

    def enter(self, h: int, l_: int, t: float) -> None:
        """Robot h comes within the interference distance of lower-id robot l at t.  h counts
        one interference unless its current leg has already counted one that has not ended
        (h still within the distance of some lower-id robot); a robot deciding at t counts
        when it gets its goal (:meth:`new_leg`).  The pair search then looks for the pair's
        separation."""
        st = self.state
        st.inside[l_][h] = True
        st.near_lower[h] += 1
        if not st.counted[h] and h not in self.rob.pending and self._alive[h]:
            st.counted[h] = True
            self.rob.interference[h] += 1

    def exit(self, h: int, l_: int, t: float) -> None:
        """Robots h and l (lower id) are farther than the interference distance again: once h
        is clear of every lower-id robot its interference has ended.  The pair search then
        looks for the pair's next contact."""
        st = self.state
        st.inside[l_][h] = False
        st.near_lower[h] -= 1
        if st.near_lower[h] == 0:
            st.counted[h] = False

    def forget(self, i: int, t: float) -> None:
        """``failure_mode="vanish"``: robot i has left the world: the pairs it was within the
        distance of are no longer."""
        st = self.state
        for k in range(self.n):
            lo, hi = (k, i) if k < i else (i, k)
            if k != i and st.inside[lo][hi]:
                st.inside[lo][hi] = False
                st.near_lower[hi] -= 1
                if st.near_lower[hi] == 0:
                    st.counted[hi] = False

    def new_leg(self, h: int, goal: int, t: float) -> None:
        """Robot h gets a new goal ("until_apart"): the reference's wait ends with the goal,
        and the new goal's first feedback finds h still within the distance of a lower-id
        robot, if it is: one more interference."""
        st = self.state
        counted = st.near_lower[h] > 0
        st.counted[h] = counted
        if counted:
            self.rob.interference[h] += 1
