"""The 2014 interference rule, ``interference_mode="until_apart"`` (a mixin of PatrolSim).

The pair search (:meth:`ContactSearch._search_pair`) finds when a pair l < h comes within
``interference_distance`` (``INTF``) and, once inside, when it is farther apart again
(``APART``, :func:`~patrol_env.sim.motion.first_apart`); these handlers keep the count.  Robot h
counts one interference when it has a goal and comes within the distance of a lower-id robot,
and none again until it is clear of every lower-id robot or gets a new goal.  Nothing moves:
the 2014 agent waits in its own loop while move_base drives on (docs/model.md, "The
``ros_2014`` preset").
"""

from __future__ import annotations


class UntilApart:
    """Interference counts of the 2014 rule (state lives on PatrolSim)."""

    def _apart_enter(self, h: int, l_: int, t: float) -> None:
        """Robot h comes within the interference distance of lower-id robot l at t.  h counts
        one interference unless its current leg has already counted one that has not ended
        (h still within the distance of some lower-id robot); a robot deciding at t counts
        when it gets its goal (:meth:`_apart_leg`).  Then the pair's separation is searched."""
        self._inside[l_][h] = True
        self._near_lower[h] += 1
        if not self._counted[h] and h not in self.pending and self.alive[h]:
            self._counted[h] = True
            self.interference[h] += 1
        self._search_pair(l_, h)

    def _apart_exit(self, h: int, l_: int, t: float) -> None:
        """Robots h and l (lower id) are farther than the interference distance again: once h
        is clear of every lower-id robot its interference has ended.  Then the pair's next
        contact is searched."""
        self._inside[l_][h] = False
        self._near_lower[h] -= 1
        if self._near_lower[h] == 0:
            self._counted[h] = False
        self._search_pair(l_, h)

    def _apart_leg(self, h: int) -> None:
        """Robot h gets a new goal ("until_apart"): the reference's wait ends with the goal,
        and the new goal's first feedback finds h still within the distance of a lower-id
        robot, if it is: one more interference."""
        counted = self._near_lower[h] > 0
        self._counted[h] = counted
        if counted:
            self.interference[h] += 1
