"""The AEC form of the parallel env (``patrol_env.env(...)``).

PettingZoo's ``parallel_to_aec`` conversion, with one change for robot failures: the parallel
env keeps every possible agent in its step dicts (a failed robot stays there with a finite
observation, a one-action mask and the team reward, docs/env.md "Robot failures"), while the
AEC API wants an agent gone for good after its final ``step(None)``.  So an agent that had
left ``env.agents`` before a parallel step is not brought back by it: the AEC env's
``agents``, ``rewards``, ``terminations``, ``truncations`` and ``infos`` hold the agents that
were live at the step's start and those that (re)joined in it.  ``observe(agent)`` answers for
every possible agent.
"""

from __future__ import annotations

from pettingzoo.utils.conversions import parallel_to_aec_wrapper


class PatrolAECEnv(parallel_to_aec_wrapper):
    """``parallel_to_aec`` of a :class:`patrol_env.env.PatrolEnv` (see the module docstring)."""

    def step(self, action) -> None:
        self._live_before = set(self.env.agents)
        super().step(action)

    def _deads_step_first(self):
        # called by the conversion right after a parallel step has set the agents: drop the
        # agents that had left before that step (they took their final step(None) then)
        keep = self._live_before | set(self.env.agents)
        gone = [a for a in self.agents if a not in keep]
        if gone:
            self.agents = [a for a in self.agents if a in keep]
            for table in (
                self.rewards,
                self._cumulative_rewards,
                self.terminations,
                self.truncations,
                self.infos,
            ):
                for a in gone:
                    table.pop(a, None)
        return super()._deads_step_first()
