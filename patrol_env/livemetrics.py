"""The per-step metrics of ``infos[agent]["metrics"]``, computed only when read.

Building the live team metrics (:meth:`patrol_env.sim.core.PatrolSim.metrics`) after every
step was about a quarter of a full ``env.step``, and most callers never read it.
:class:`LiveMetrics` is a read-only mapping bound to the env's step: the first read computes
the dict from the simulator (then cached), so the values are exactly those of the step that
returned it.  Once the env has stepped again (or been reset) the state it describes is gone, so
a *first* read after that raises :class:`StaleMetricsError`; a mapping read during its own step
keeps its values for good (copy it with ``dict(m)`` to keep a plain dict).  Copying,
deep-copying and pickling give the computed plain dict.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Any


class StaleMetricsError(RuntimeError):
    """The metrics of a step were first read after the env had moved on."""


class LiveMetrics(Mapping):
    """Lazy read-only view of the live metrics of one env step (see the module docstring)."""

    __slots__ = ("_env", "_stamp", "_data", "_compute")

    def __init__(self, env: Any, stamp: int, compute: Callable[[], dict] | None = None) -> None:
        """``env`` has ``_step_id`` (the stamp of its current state) and ``sim``; ``compute``
        builds the dict (default ``env.sim.metrics``)."""
        self._env = env
        self._stamp = stamp
        self._data: dict | None = None
        self._compute = compute

    def _get(self) -> dict:
        data = self._data
        if data is None:
            if self._env._step_id != self._stamp:
                raise StaleMetricsError(
                    "infos[agent]['metrics'] of an earlier step was first read after the env "
                    "stepped again (or was reset), so the state it describes is gone: read it "
                    "(or copy it with dict(...)) before the next step, or call "
                    "env.unwrapped.sim.metrics() for the metrics now")
            data = self._data = (self._compute or self._env.sim.metrics)()
        return data

    def __getitem__(self, key: str) -> Any:
        return self._get()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())

    def __contains__(self, key: object) -> bool:
        return key in self._get()

    def __repr__(self) -> str:
        return repr(self._get()) if self._data is not None or \
            self._env._step_id == self._stamp else "<LiveMetrics of a past step, never read>"

    def __copy__(self) -> dict:
        return dict(self._get())

    def __deepcopy__(self, memo: dict) -> dict:
        import copy

        return copy.deepcopy(self._get(), memo)

    def __reduce__(self):
        return (dict, (self._get(),))
