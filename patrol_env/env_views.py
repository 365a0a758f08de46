"""The parallel env's per-step dicts, made when read: a thin view over the step's records.

``PatrolEnv.step`` returns ``observations`` (:class:`StepObservations`) and ``infos``
(:class:`StepInfos`): dicts agent -> entry whose entries are made on first lookup, so a step
costs the same whatever the team size when a caller reads only the deciding robots.  An
info's per-robot entries are snapshots taken with the step (:class:`StepRecord`); its team
metrics are converted once per step, for all agents, on the first read of one of them, and a
read after the next step raises :class:`StaleInfoError`.  The flat observation rows are
written by the encoder (:func:`patrol_env.encode.write_flat`, B = 1) from the snapshot the
step takes (:class:`FlatRows`), all rows at once on the first read, so their values are those
of their step however late they are read.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from patrol_env.encode import FlatLayout, Snapshot, write_flat

if TYPE_CHECKING:
    from patrol_env.env import PatrolEnv

#: the value of a team metric in the infos (and the batched env's arrays) while it is not
#: defined (``None`` in ``metrics()``): every such metric is >= 0 once defined, and -1.0
#: equals itself, so checkers that compare infos (PettingZoo's seed tests) can, and stacked
#: arrays stay finite
UNDEFINED = -1.0


def info_scalars(metrics: dict) -> dict[str, float]:
    """The numeric entries of a metrics dict as floats (None becomes :data:`UNDEFINED`;
    nested dicts and lists are left out: the full dict comes from ``env.metrics()``)."""
    out = {}
    for k, v in metrics.items():
        t = type(v)
        if t is float:  # the common cases first (exact types; bool is not int here)
            out[k] = v
        elif t is int:
            out[k] = float(v)
        elif v is None:
            out[k] = UNDEFINED
        elif isinstance(v, (bool, int, float, np.integer, np.floating)):
            out[k] = float(v)
    return out


class StaleInfoError(RuntimeError):
    """Team metrics of an earlier step's infos read after the env stepped or reset again."""


#: the per-robot entries of every agent's info (the team metrics follow them)
ROBOT_INFO_KEYS = ("decision", "time", "elapsed", "vertex", "goal")


class StepRecord:
    """What one step's infos read: a snapshot of the per-robot entries, and the team metrics
    converted once, on the first read, while the env is still at that step."""

    __slots__ = (
        "env",
        "token",
        "pending",
        "vertex",
        "goal",
        "time",
        "elapsed",
        "with_team",
        "_team",
        "possible",
        "index",
    )

    def __init__(self, env: PatrolEnv, elapsed: float, with_team: bool) -> None:
        sim = env.sim
        self.env = env
        self.token = env._step_token
        self.pending = frozenset(sim.pending)
        self.vertex = list(sim.vertex)
        self.goal = list(sim.goal)
        self.time = sim.now
        self.elapsed = elapsed
        self.with_team = with_team
        self._team: dict[str, float] | None = None
        self.possible = env.possible_agents
        self.index = env._index

    def team(self) -> dict[str, float]:
        if not self.with_team:
            return {}
        if self._team is None:
            if self.token != self.env._step_token:
                raise StaleInfoError(
                    "team metrics of an earlier step's infos read after the env stepped or "
                    "reset: they are computed when first read, so read them (or copy an "
                    "info with dict(info)) before the next step"
                )
            self._team = info_scalars(self.env.metrics())
        return self._team


class _LazyDict(dict):
    """A dict whose entries are made when first needed: a lookup of one key goes through
    :meth:`_get` (the fast path); any other use fills every entry first (:meth:`_fill`),
    after which it is a plain dict (mutations included)."""

    __slots__ = ("_full",)

    def __init__(self) -> None:
        super().__init__()
        self._full = False

    def _entries(self):  # pragma: no cover - every subclass defines it
        raise NotImplementedError

    def _get(self, key):
        """The value of ``key`` without filling (KeyError when there is none)."""
        raise NotImplementedError  # pragma: no cover

    def _fill(self) -> _LazyDict:
        if not self._full:
            entries = self._entries()  # may raise (StaleInfoError): then stay lazy
            dict.update(self, entries)
            self._full = True
        return self

    def __getitem__(self, key):
        if self._full:
            return dict.__getitem__(self, key)
        return self._get(key)

    def get(self, key, default=None):
        try:
            return self[key]
        except KeyError:
            return default

    def __iter__(self):
        return dict.__iter__(self._fill())

    def __reversed__(self):
        return dict.__reversed__(self._fill())

    def __len__(self) -> int:
        return dict.__len__(self._fill())

    def __contains__(self, key: object) -> bool:
        return dict.__contains__(self._fill(), key)

    def keys(self):
        return dict.keys(self._fill())

    def items(self):
        return dict.items(self._fill())

    def values(self):
        return dict.values(self._fill())

    def copy(self) -> dict:
        return dict(dict.items(self._fill()))

    def __eq__(self, other) -> bool:
        return dict.__eq__(self._fill(), other)

    def __ne__(self, other) -> bool:
        return dict.__ne__(self._fill(), other)

    __hash__ = None

    def __repr__(self) -> str:
        return dict.__repr__(self._fill())

    def __reduce__(self):
        return (dict, (self.copy(),))

    def __deepcopy__(self, memo) -> dict:
        import copy

        return {k: copy.deepcopy(v, memo) for k, v in dict.items(self._fill())}

    def __or__(self, other):
        return self.copy() | other

    def __ror__(self, other):
        return other | self.copy()

    def _mutating(name):  # noqa: N805 - a helper building the methods below
        base = getattr(dict, name)

        def method(self, *args, **kwargs):
            return base(self._fill(), *args, **kwargs)

        method.__name__ = name
        return method

    __setitem__ = _mutating("__setitem__")
    __delitem__ = _mutating("__delitem__")
    __ior__ = _mutating("__ior__")
    pop = _mutating("pop")
    popitem = _mutating("popitem")
    setdefault = _mutating("setdefault")
    update = _mutating("update")
    clear = _mutating("clear")
    del _mutating


class AgentInfo(_LazyDict):
    """One agent's info of one step (a dict): ``decision``, ``time``, ``elapsed``, ``vertex``,
    ``goal`` (snapshots), then the team metrics' numeric entries, shared by the step's infos
    and converted on the first read of one of them (see the module docstring)."""

    __slots__ = ("_rec", "_i")

    def __init__(self, rec: StepRecord, i: int) -> None:
        # dict.__init__ with no arguments does nothing: the slots are all there is to set
        self._full = False
        self._rec = rec
        self._i = i

    def __getitem__(self, key):
        if self._full:
            return dict.__getitem__(self, key)
        rec = self._rec
        if key == "decision":
            return self._i in rec.pending
        if key == "goal":
            return rec.goal[self._i]
        if key == "vertex":
            return rec.vertex[self._i]
        return self._get(key)

    def _get(self, key):
        rec = self._rec
        if key == "decision":
            return self._i in rec.pending
        if key == "vertex":
            return rec.vertex[self._i]
        if key == "goal":
            return rec.goal[self._i]
        if key == "time":
            return rec.time
        if key == "elapsed":
            return rec.elapsed
        return rec.team()[key]

    def __contains__(self, key: object) -> bool:
        if not self._full and key in ROBOT_INFO_KEYS:
            return True
        return dict.__contains__(self._fill(), key)

    def __deepcopy__(self, memo) -> dict:
        import copy

        atomic = (float, int, bool)  # the env's entries; a caller's own ones are copied deeply
        return {
            k: v if type(v) in atomic else copy.deepcopy(v, memo)
            for k, v in dict.items(self._fill())
        }

    def _entries(self) -> dict:
        rec, i = self._rec, self._i
        out = {
            "decision": i in rec.pending,
            "time": rec.time,
            "elapsed": rec.elapsed,
            "vertex": rec.vertex[i],
            "goal": rec.goal[i],
        }
        out.update(rec.team())
        return out


class _AgentDict(_LazyDict):
    """A dict agent -> entry whose entries are made when first looked up."""

    __slots__ = ("_index", "_possible")

    def __init__(self, env: PatrolEnv) -> None:
        # dict.__init__ with no arguments does nothing: the slots are all there is to set
        self._full = False
        self._index, self._possible = env._index, env.possible_agents

    def _make(self, i: int):  # pragma: no cover - subclasses
        raise NotImplementedError

    def _get(self, agent):
        if dict.__contains__(self, agent):
            return dict.__getitem__(self, agent)
        i = self._index.get(agent)
        if i is None:
            raise KeyError(agent)
        entry = self._make(i)
        dict.__setitem__(self, agent, entry)
        return entry

    def __contains__(self, agent: object) -> bool:
        if not self._full:
            return agent in self._index
        return dict.__contains__(self, agent)

    def __len__(self) -> int:
        return len(self._possible) if not self._full else dict.__len__(self)

    def _entries(self) -> dict:
        """Every agent's entry in the order of the possible agents (made where missing)."""
        out = {}
        make = self._make
        for i, a in enumerate(self._possible):  # robot i is possible agent i
            e = dict.get(self, a)
            out[a] = make(i) if e is None else e
        return out


class StepInfos(_AgentDict):
    """A step's ``infos``: a dict agent -> :class:`AgentInfo` whose entries are made when first
    looked up, so a step costs the same whatever the team size (iteration and the views cover
    every agent)."""

    __slots__ = ("_rec",)

    def __init__(self, rec: StepRecord) -> None:
        self._full = False  # _AgentDict.__init__, flattened (made every step)
        self._index, self._possible = rec.index, rec.possible
        self._rec = rec

    def __getitem__(self, agent):
        entry = dict.get(self, agent)
        if entry is None:
            i = self._index.get(agent)
            if i is None:
                raise KeyError(agent)
            entry = AgentInfo(self._rec, i)
            dict.__setitem__(self, agent, entry)
        return entry

    def _make(self, i: int) -> AgentInfo:
        return AgentInfo(self._rec, i)

    @property
    def deciding(self) -> list[int]:
        """The deciding robots' ids, ascending (no per-agent lookups)."""
        return sorted(self._rec.pending)

    @property
    def agents(self) -> list[str]:
        """Every agent's name, by robot id (the keys, without making entries)."""
        return self._rec.possible

    @property
    def goals(self) -> list[int]:
        """Every robot's goal at this step, by id (a copy)."""
        return list(self._rec.goal)


class FlatRows:
    """A step's flat observations: the encoder's snapshot taken with the step, every row
    written at once (B = 1 of :func:`patrol_env.encode.write_flat`, into a fresh array) on
    the first read."""

    __slots__ = ("layout", "snap", "_rows")

    def __init__(self, layout: FlatLayout, snap: Snapshot) -> None:
        self.layout, self.snap = layout, snap
        self._rows: np.ndarray | None = None

    def all_rows(self) -> np.ndarray:
        """Every robot's observation, (n, 5m+1) float32 (one array, written once)."""
        rows = self._rows
        if rows is None:
            out = np.zeros((1, self.snap.n, self.layout.size), dtype=np.float32)
            write_flat(out, self.layout, self.snap)
            rows = self._rows = out[0]
        return rows

    def row(self, i: int) -> np.ndarray:
        """Robot i's observation (a row of :meth:`all_rows`)."""
        return self.all_rows()[i]


#: the keys of one agent's observation entry
OBSERVATION_KEYS = ("observation", "action_mask")


class AgentObservation(_LazyDict):
    """One agent's flat observation of one step, a dict ``{"observation", "action_mask"}``:
    the mask is a row of the env's read-only tables; the observation row is written (with the
    step's other rows, :class:`FlatRows`) on the first read of it, so a caller that reads
    only the masks writes no rows."""

    __slots__ = ("_rows", "_i", "_mask")

    def __init__(self, rows: FlatRows, i: int, mask: np.ndarray) -> None:
        self._full = False
        self._rows, self._i, self._mask = rows, i, mask

    def __getitem__(self, key):
        if not self._full and key == "action_mask":
            return self._mask
        return dict.__getitem__(self._fill(), key)

    def _get(self, key):
        return self[key]

    def __contains__(self, key: object) -> bool:
        if not self._full:
            return key in OBSERVATION_KEYS
        return dict.__contains__(self, key)

    def _entries(self) -> dict:
        return {"observation": self._rows.row(self._i), "action_mask": self._mask}


class StepObservations(_AgentDict):
    """A step's observations: a dict agent -> ``{"observation", "action_mask"}`` whose entries
    are made when first looked up (flat mode: an :class:`AgentObservation` over the step's
    snapshot, :class:`FlatRows`; graph observations built with the step; see
    ``_observations``)."""

    __slots__ = ("_rows", "_env", "_rec")

    def __init__(self, rows, env: PatrolEnv, rec: StepRecord) -> None:
        self._full = False  # _AgentDict.__init__, flattened (made every step)
        self._index, self._possible = env._index, env.possible_agents
        self._rows, self._env, self._rec = rows, env, rec

    def __getitem__(self, agent):
        entry = dict.get(self, agent)
        return entry if entry is not None else self._get(agent)

    def _make(self, i: int) -> dict:
        rows, mask = self._rows, self._env._mask_of(self._rec, i)
        if type(rows) is FlatRows:
            return AgentObservation(rows, i, mask)
        return {"observation": rows[i], "action_mask": mask}
