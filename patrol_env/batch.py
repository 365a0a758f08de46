"""Many patrol episodes stepped in one call, arrays in and out (a Gymnasium vector env).

    import patrol_env
    benv = patrol_env.make_batch("cumberland", 16, n_robots=8)
    obs, info = benv.reset(seed=0)
    while True:
        actions = policy(obs)                       # int array (B, N)
        obs, rewards, terminated, truncated, info = benv.step(actions)

``make_batch(map, num_envs, maps=None, **options)`` builds a :class:`PatrolBatchEnv` of
``num_envs`` (B) independent episodes, each run by its own :class:`patrol_env.env.PatrolEnv`
(``options`` are :class:`~patrol_env.config.PatrolConfig` fields, as for :func:`patrol_env.make`)
driven through its thin layer (``check_goals`` / ``apply_checked`` / ``advance``): the same
validation, rewards and trajectories as ``PatrolEnv.step``, without per-agent dicts.

Shapes
------
With N the largest team and V the largest map (or ``max_vertices`` in graph mode) over the map
entries:

==================  ======================  ==================================================
``obs`` key         shape, dtype            content
==================  ======================  ==================================================
``observation``     (B, N, 5V+1) float32    flat mode: the parallel env's observation, each of
                                            its five m-blocks padded to V (identical when
                                            m = V); graph mode: a dict of the
                                            :mod:`patrol_env.graph_obs` arrays with a leading
                                            (B, N)
``action_mask``     (B, N, V) int8          the parallel env's masks (padding vertices 0); a
                                            padding robot has the one-hot of action 0
``deciding``        (B, N) bool             the robots whose action this step reads (never
                                            a failed robot)
``robot_mask``      (B, N) bool             the robots that exist (False: padding)
``state``           (B, V + N(4V+1) + 1)    ``env.state()`` (:mod:`patrol_env.state`) with
                    float32                 every block padded to V and N
==================  ======================  ==================================================

``step(actions)``: ``actions`` an integer array (B, N); only the deciding robots' entries are
read (checked for every episode before any is applied, so a rejected step changes nothing).
Returns ``obs``, ``rewards`` (B, N) float64 (the parallel env's rewards; 0 for padding),
``terminated`` (B,) (always False), ``truncated`` (B,) (time reached ``duration``) and ``info``.

``info``: ``time`` and ``elapsed`` (B,) float64, and every numeric live team metric of
``PatrolEnv.metrics()`` as a (B,) float64 array by name (``UNDEFINED`` = -1.0 where not defined
yet, as in the parallel env's infos: docs/env.md), computed for all
episodes when the first of them is read, once per step; read them before the next ``step`` or
``reset`` (a later read raises instead of returning another step's values); among them
``robots_remaining`` and ``robot_failures`` (robot failures, docs/model.md "Robot failures": a
failed robot never decides, and reads in ``observation`` and ``state`` like an absent one, as
in the parallel env; ``robot_mask`` still marks it as existing).

Autoreset
---------
``autoreset_mode="same_step"`` (default; Gymnasium's ``AutoresetMode.SAME_STEP``): an episode
that ends in a step is reset within that step; the returned ``obs`` and ``info`` rows are the
new episode's first (its ``rewards`` row and ``truncated`` are the finished episode's), and ``info["final_obs"]`` (the same dict layout, rows valid where
``info["_final_obs"]``) and ``info["final_info"]`` (team metrics by name, (B,) arrays, -1.0
elsewhere; mask ``info["_final_info"]``) keep the finished episodes' last observation and final
metrics.  ``autoreset_mode="disabled"``: finished episodes stay finished (their rows are frozen,
stepping them raises) until ``reset(options={"reset_mask": mask})`` resets the masked ones.

Seeds and map sampling
----------------------
``reset(seed=s)`` sets the base seed s (an int; None at the first reset draws one from the OS).
Episode j (0, 1, ... counted per env since that reset) of env k uses
``ss = numpy.random.SeedSequence(s, spawn_key=(k, j)).generate_state(2)``: its parallel env is
reset with ``seed=int(ss[0])`` (:meth:`PatrolBatchEnv.episode_seed`), and with ``maps=[...]``
its map entry is drawn by ``numpy.random.default_rng(int(ss[1]))`` (uniformly over the list, or
``maps(rng)`` for a callable).  ``maps`` entries are a map or ``(map, n_robots)``, as in the
decision view; a callable needs ``max_robots`` and ``max_vertices`` so the padding is known in
advance.

Cost
----
Buffers are preallocated; per episode and step the Python work is the deciding robots' goals,
the simulator's events and a fixed number of whole-array numpy operations (no per-robot Python
loop except the state's positions of the travelling robots).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from patrol_env import validate
from patrol_env.config import MAX_ROBOTS
from patrol_env.encode import (
    Constants,
    FlatLayout,
    Snapshot,
    StateLayout,
    write_flat,
    write_nodes,
    write_state,
)
from patrol_env.encode.leg_table import LegTable
from patrol_env.env import UNDEFINED, ActionError, PatrolEnv, info_scalars, make

AUTORESET_MODES = ("same_step", "disabled")


class StaleInfoError(RuntimeError):
    """Lazy team metrics read after the env stepped or reset again."""


class BatchInfo(Mapping):
    """A step's info: eager entries plus the team metrics of every episode, computed as (B,)
    arrays when the first one is read (see the module docstring)."""

    def __init__(self, owner: PatrolBatchEnv, eager: dict[str, Any]) -> None:
        self._owner = owner
        self._token = owner._token
        self._eager = eager
        self._team: dict[str, np.ndarray] | None = None

    def _metrics(self) -> dict[str, np.ndarray]:
        if self._team is None:
            if self._token != self._owner._token:
                raise StaleInfoError(
                    "team metrics of an earlier step read after the batched "
                    "env stepped or reset; read them (or dict(info)) first"
                )
            self._team = self._owner._team_arrays(range(self._owner.num_envs))
        return self._team

    def __getitem__(self, key: str):
        if key in self._eager:
            return self._eager[key]
        return self._metrics()[key]

    def __contains__(self, key: object) -> bool:
        return key in self._eager or key in self._metrics()

    def __iter__(self):
        yield from self._eager
        yield from (k for k in self._metrics() if k not in self._eager)

    def __len__(self) -> int:
        return len(set(self._eager) | set(self._metrics()))

    def __repr__(self) -> str:
        return f"BatchInfo({dict(self)!r})"


class _Slot:
    """One map entry's parallel env in one batch position, with its padded tables."""

    def __init__(self, env: PatrolEnv, V: int, key: Any) -> None:
        self.env = env
        self.key = key  # the map entry (slots of one entry have equal tables)
        self.sim = env.sim
        m, n = env.n_vertices, env.config.world.n_robots
        self.m, self.n = m, n
        choice = np.zeros((V, V), dtype=np.int8)
        keep = np.zeros((V, V), dtype=np.int8)
        k = env._choice.shape[0]
        choice[:k, :k] = env._choice
        keep[:k, :k] = env._keep
        self.choice, self.keep = choice, keep
        self.rows = np.arange(n)
        self.duration = float(env.config.world.duration)
        self.graph_obs = env._graph_obs
        self.consts = Constants.of_configs([env.config])
        g = self.graph_obs
        #: what the encoder's snapshot of this episode takes (the robots' knowledge, whom
        #: they see in graph mode, the visit statistics)
        self.sight = g is not None
        self.visit_stats = g is not None and g.visit_stats

    def snapshot(self) -> Snapshot:
        """The encoder's snapshot of this episode now (positions included, for the state)."""
        return Snapshot.take(
            [self.sim],
            self.consts,
            motion=True,
            knowledge=True,
            sight=self.sight,
            visit_stats=self.visit_stats,
        )


def _entry_key(entry: Any) -> Any:
    if isinstance(entry, list):
        entry = tuple(entry)
    return entry if isinstance(entry, (str, tuple)) else id(entry)


class PatrolBatchEnv(VectorEnv):
    """``num_envs`` patrol episodes stepped together, a Gymnasium vector env (see the module
    docstring; the guide: docs/env.md, "Batched and TorchRL envs")."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        map: Any = "office",
        num_envs: int = 1,
        *,
        maps: Any = None,
        autoreset_mode: str = "same_step",
        copy: bool = True,
        max_robots: int | None = None,
        **options: Any,
    ) -> None:
        num_envs = validate.count(num_envs, "make_batch: num_envs", 1, validate.MAX_NUM_ENVS)
        if not (isinstance(autoreset_mode, str) and autoreset_mode in AUTORESET_MODES):
            raise validate.fail("make_batch: autoreset_mode", autoreset_mode, AUTORESET_MODES)
        copy = validate.flag(copy, "make_batch: copy")
        if max_robots is not None:
            max_robots = validate.count(max_robots, "make_batch: max_robots", 1, MAX_ROBOTS)
        if "render_mode" in options or "info_metrics" in options:
            raise TypeError(
                "make_batch: render_mode and info_metrics are options of the parallel env only"
            )
        if maps is None:
            maps = [validate.map_entry(map, "make_batch: map")]
        else:
            maps = validate.map_specs(maps, "make_batch: maps")
        self.autoreset_mode = autoreset_mode
        self.metadata = {
            "autoreset_mode": AutoresetMode.SAME_STEP
            if autoreset_mode == "same_step"
            else AutoresetMode.DISABLED
        }
        self.copy = copy
        self.num_envs = num_envs
        self._options = dict(options)
        self._maps = maps
        if callable(maps):
            if max_robots is None or options.get("max_vertices") is None:
                raise validate.InputError(
                    "make_batch: maps=callable needs max_robots and max_vertices (the padding "
                    "must be known before the first draw)"
                )
            self._entries: list[Any] = []
            first = validate.map_entry(maps(np.random.default_rng(0)), "make_batch: maps(rng)")
            probe = [self._make(first)]
        else:
            self._entries = list(maps)
            first = self._entries[0]
            probe = [self._make(e) for e in self._entries]
        self.graph_mode = probe[0].config.env.observation.mode == "graph"
        N = max_robots if max_robots is not None else max(e.config.world.n_robots for e in probe)
        V = options.get("max_vertices") or max(e.n_vertices for e in probe)
        self.N, self.V = int(N), int(V)
        for entry, env in zip([first] if callable(maps) else self._entries, probe):
            self._check_fits(entry, env)
        self._check_size(num_envs, len(probe[0]._graph_obs.features) if self.graph_mode else 0)
        if self.graph_mode:  # every entry's graph observation padded to the same V
            self._options["max_vertices"] = self.V
        #: env k -> (base seed, episode index, its planned (seed, slot)): the next episode of a
        #: sampled-maps batch, drawn and checked before a step advances anything
        self._upcoming: dict[int, tuple[int, int, tuple[int, _Slot]]] = {}
        self._cache: list[dict[Any, _Slot]] = [{} for _ in range(num_envs)]
        # every position serves the first entry until its first reset
        self._slots: list[_Slot] = [self._slot(k, first) for k in range(num_envs)]
        B, N, V = num_envs, self.N, self.V
        #: the padded layouts of ``observation`` (flat mode) and ``state``
        self.flat_layout = FlatLayout(V)
        self.state_layout = StateLayout(V, N)
        self.state_size = self.state_layout.size
        self._build_buffers()
        self.single_action_space = spaces.MultiDiscrete(np.full(N, V))
        self.action_space = spaces.MultiDiscrete(np.full((B, N), V))
        self.single_observation_space = self._single_space()
        self.observation_space = batch_space(self.single_observation_space, B)
        self._base_seed: int | None = None
        self._episode = np.zeros(B, dtype=np.int64)
        self._done = np.ones(B, dtype=bool)
        self._token = 0
        self._started = False

    # ---- construction ---------------------------------------------------------------------
    def _make(self, entry: Any) -> PatrolEnv:
        opts = dict(self._options)
        the_map = entry
        if isinstance(entry, (tuple, list)):
            the_map, opts["n_robots"] = entry
        return make(the_map, **opts)

    def _check_fits(self, entry: Any, env: PatrolEnv) -> None:
        n = env.config.world.n_robots
        if n > self.N or env.n_vertices > self.V:
            raise validate.InputError(
                f"make_batch: maps: {validate.show(entry)} has {n} robots "
                f"and {env.n_vertices} vertices, more than the padding ({self.N} robots, "
                f"{self.V} vertices; max_robots and max_vertices set it)"
            )

    def _check_size(self, B: int, F: int) -> None:
        """Refuse, before allocating, buffers larger than ``validate.MAX_BATCH_BYTES``."""
        N, V = self.N, self.V
        per_robot = (V * F + V * V + V + 3) * 4 if F else FlatLayout(V).size * 4
        total = B * (N * (per_robot + V + 2 + 8) + 4 * StateLayout(V, N).size + 32)
        if total > validate.MAX_BATCH_BYTES:
            raise validate.InputError(
                f"make_batch: {B} envs x {N} robots x {V} vertices need "
                f"{total / 2**30:.1f} GiB of buffers, more than MAX_BATCH_BYTES "
                f"({validate.MAX_BATCH_BYTES / 2**30:g} GiB): use fewer envs (num_envs), "
                f"robots (max_robots) or vertices (max_vertices)"
            )

    def _slot(self, k: int, entry: Any) -> _Slot:
        key = _entry_key(entry)
        slot = self._cache[k].get(key)
        if slot is None:
            env = self._make(entry)
            self._check_fits(entry, env)
            slot = _Slot(env, self.V, key)
            self._share_caches(slot, key)
            self._cache[k][key] = slot
        return slot

    def _share_caches(self, slot: _Slot, key: Any) -> None:
        """Let the positions serving one map entry share the simulator's route caches (pure
        functions of the graph and config, filled on first use), so that B episodes warm
        them once instead of B times."""
        for cache in self._cache:
            other = cache.get(key)
            if other is not None:
                slot.sim.legs.share_caches(other.sim.legs)  # sim/legs.py owns the caches
                return

    def _single_space(self) -> spaces.Dict:
        N, V = self.N, self.V
        if self.graph_mode:
            first = next(iter(self._cache[0].values())).env
            g = first._graph_obs.space
            obs_space = spaces.Dict(
                {
                    key: spaces.Box(
                        np.broadcast_to(s.low, (N, *s.shape)),
                        np.broadcast_to(s.high, (N, *s.shape)),
                        dtype=s.dtype,
                    )
                    for key, s in g.spaces.items()
                }
            )
        else:
            low, high = self.flat_layout.bounds()
            shape = (N, self.flat_layout.size)
            obs_space = spaces.Box(
                np.broadcast_to(low, shape), np.broadcast_to(high, shape), dtype=np.float32
            )
        s_low, s_high = self.state_layout.bounds()
        return spaces.Dict(
            {
                "observation": obs_space,
                "action_mask": spaces.Box(0, 1, (N, V), dtype=np.int8),
                "deciding": spaces.Box(0, 1, (N,), dtype=np.bool_),
                "robot_mask": spaces.Box(0, 1, (N,), dtype=np.bool_),
                "state": spaces.Box(s_low, s_high, dtype=np.float32),
            }
        )

    def _build_buffers(self) -> None:
        B, N, V = self.num_envs, self.N, self.V
        if self.graph_mode:
            first = next(iter(self._cache[0].values())).env
            F = len(first._graph_obs.features)
            self._obs = {
                "nodes": np.zeros((B, N, V, F), dtype=np.float32),
                "edges": np.zeros((B, N, V, V), dtype=np.float32),
                "node_mask": np.zeros((B, N, V), dtype=np.int8),
                "robot": np.zeros((B, N, 2), dtype=np.float32),
                "time": np.zeros((B, N, 1), dtype=np.float32),
            }
        else:
            self._obs = np.zeros((B, N, self.flat_layout.size), dtype=np.float32)
        self._mask = np.zeros((B, N, V), dtype=np.int8)
        self._deciding = np.zeros((B, N), dtype=bool)
        self._robot_mask = np.zeros((B, N), dtype=bool)
        self._state = np.zeros((B, self.state_size), dtype=np.float32)
        self._rewards = np.zeros((B, N))
        self._time = np.zeros(B)
        self._elapsed = np.zeros(B)
        self._legs = LegTable()  # the travelling robots' legs, refreshed per step
        self._consts: tuple[tuple[int, ...], Constants] | None = None

    # ---- seeds ----------------------------------------------------------------------------
    @staticmethod
    def episode_seeds(base_seed: int, k: int, j: int) -> tuple[int, int]:
        """(parallel env seed, map draw seed) of episode j of env k (module docstring)."""
        ss = np.random.SeedSequence(base_seed, spawn_key=(k, j)).generate_state(2)
        return int(ss[0]), int(ss[1])

    def episode_seed(self, k: int, j: int) -> int:
        """The parallel env seed of episode j of env k under the current base seed."""
        if self._base_seed is None:
            raise RuntimeError("episode_seed() needs a reset first")
        return self.episode_seeds(self._base_seed, k, j)[0]

    # ---- API ------------------------------------------------------------------------------
    @property
    def envs(self) -> list[PatrolEnv]:
        """The parallel env currently serving each position (read-only use)."""
        return [s.env for s in self._slots]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset every episode (or those of ``options["reset_mask"]``, shape (B,)).

        Everything is checked (the seed, the options, the mask, each episode's drawn map
        against the padding) before anything changes: a rejected reset leaves the base seed,
        the episode counters and the episodes as they were."""
        opts = validate.options(options, "reset(options=...)", ("reset_mask",))
        mask = opts.get("reset_mask")
        if seed is not None:
            if isinstance(seed, (list, tuple, np.ndarray)):
                raise validate.InputError(
                    "reset(seed=...): one base seed (int); the episodes' seeds "
                    "derive from it (see the module docstring)"
                )
            base = validate.seed(seed, "reset(seed=...)")
            episodes = np.zeros_like(self._episode)
        else:
            base = self._base_seed
            if base is None:
                base = int(np.random.SeedSequence().entropy % 2**63)
            episodes = self._episode.copy()
        if mask is None:
            which = list(range(self.num_envs))
        else:
            m = validate.mask(mask, "reset(options={'reset_mask': ...})", self.num_envs)
            if not self._started and not m.all():
                raise validate.InputError(
                    "reset(options={'reset_mask': ...}): the first reset must reset every episode"
                )
            which = np.flatnonzero(m).tolist()
        plans = {k: self._plan(base, k, int(episodes[k])) for k in which}
        self._base_seed = base
        self._episode[:] = episodes
        self._token += 1
        for k in which:
            self._start(k, plans[k])
        self._started = True
        self._elapsed[which] = 0.0
        return self._out_obs(), BatchInfo(self, self._eager_info())

    def step(self, actions):
        """Step every episode once (see the module docstring)."""
        if not self._started:
            raise RuntimeError("step() before reset()")
        acts = np.asarray(actions)
        B, N = self.num_envs, self.N
        if acts.shape != (B, N) or acts.dtype.kind not in "iu":
            raise ActionError(
                f"step(): actions must be an integer array of shape ({B}, {N}), "
                f"got {acts.dtype} {acts.shape}"
            )
        if self.autoreset_mode == "disabled" and self._done.any():
            raise RuntimeError(
                f"step(): episodes {np.flatnonzero(self._done).tolist()} are "
                f"finished; reset them (options={{'reset_mask': ...}})"
            )
        if self.autoreset_mode == "same_step" and callable(self._maps):
            for k in range(B):  # a finished episode's next map, drawn and checked now
                self._upcoming_plan(k)
        rows = acts.tolist()
        checked = []
        for k, slot in enumerate(self._slots):  # check every episode before applying any
            pending = slot.sim.pending
            row = rows[k]
            if len(pending) == 1:
                i = pending[0]
                checked.append(slot.env.check_goals({i: row[i]}, "make_batch"))
            else:
                checked.append(slot.env.check_goals({i: row[i] for i in pending}, "make_batch"))
        self._token += 1
        rewards = self._rewards
        done_any = False
        uniform = self._uniform()
        for k, slot in enumerate(self._slots):
            env = slot.env
            env.apply_checked(checked[k])
            elapsed, rew = env.advance()
            rewards[k, : slot.n] = rew
            self._elapsed[k] = elapsed
            if not uniform:
                self._write(k)
            if slot.sim.done:
                self._done[k] = True
                done_any = True
        if uniform:
            self._write_all()
        out_rewards = rewards.copy()  # the finished episodes' last rewards, before resets
        truncated = self._done.copy()
        terminated = np.zeros(B, dtype=bool)
        eager: dict[str, Any] = {}
        if done_any:
            done = np.flatnonzero(truncated).tolist()
            final_obs = self._out_obs(force_copy=True)
            final_info = self._team_arrays(done, fill=True)
            if self.autoreset_mode == "same_step":
                for k in done:
                    self._start(k)
                eager["final_obs"] = final_obs
                eager["_final_obs"] = truncated.copy()
                eager["final_info"] = final_info
                eager["_final_info"] = truncated.copy()
            else:
                eager["final_info"] = final_info
                eager["_final_info"] = truncated.copy()
        eager.update(self._eager_info())
        return (self._out_obs(), out_rewards, terminated, truncated, BatchInfo(self, eager))

    def metrics(self, k: int) -> dict:
        """Episode k's live team metrics (``PatrolEnv.metrics()``, the full dict)."""
        return self._slots[k].env.metrics()

    def summary(self, k: int) -> dict:
        """Episode k's summary (``PatrolEnv.summary()``)."""
        return self._slots[k].env.summary()

    def close(self, **kwargs) -> None:
        for cache in self._cache:
            for slot in cache.values():
                slot.env.close()

    # ---- internals ------------------------------------------------------------------------
    def _plan(self, base: int, k: int, j: int) -> tuple[int, _Slot]:
        """(parallel env seed, slot) of episode j of env k under base seed ``base``: its map
        drawn and checked against the padding (raises before anything changes)."""
        up = self._upcoming.get(k)
        if up is not None and up[:2] == (base, j):
            return up[2]
        seed, draw = self.episode_seeds(base, k, j)
        if callable(self._maps):
            entry = validate.map_entry(
                self._maps(np.random.default_rng(draw)), "make_batch: maps(rng)"
            )
        elif len(self._entries) > 1:
            entry = self._entries[int(np.random.default_rng(draw).integers(len(self._entries)))]
        else:
            entry = self._entries[0]
        plan = (seed, self._slot(k, entry))
        if callable(self._maps):
            self._upcoming[k] = (base, j, plan)
        return plan

    def _upcoming_plan(self, k: int) -> tuple[int, _Slot]:
        """The plan of env k's next episode (the one an autoreset would start)."""
        return self._plan(self._base_seed, k, int(self._episode[k]))

    def _start(self, k: int, plan: tuple[int, _Slot] | None = None) -> None:
        """Start env k's next episode (its seed and map from the base seed)."""
        j = int(self._episode[k])
        seed, slot = plan if plan is not None else self._upcoming_plan(k)
        self._episode[k] = j + 1
        self._slots[k] = slot
        slot.env.start_episode(seed)
        self._done[k] = False
        n = slot.n
        # clear the episode's rows (a new entry may have another team size or map)
        if self.graph_mode:
            for buf in self._obs.values():
                buf[k] = 0
            g = slot.graph_obs
            self._obs["edges"][k, :n] = g.edges
            self._obs["node_mask"][k, :n] = g.node_mask
            self._obs["robot"][k, :n, 0] = slot.rows
            self._obs["robot"][k, :n, 1] = n
        else:
            self._obs[k] = 0
        self._mask[k] = 0
        self._mask[k, n:, 0] = 1  # padding robots: one valid action (never read)
        self._robot_mask[k] = False
        self._robot_mask[k, :n] = True
        self._state[k] = 0
        self._rewards[k] = 0.0
        self._write(k)

    def _write(self, k: int) -> None:
        """Write episode k's observations, masks, deciding flags and state into the buffers
        (B = 1 of the encoder, into the episode's rows)."""
        slot = self._slots[k]
        sim = slot.sim
        n = slot.n
        pending = sim.pending
        self._time[k] = sim.now
        snap = slot.snapshot()
        v, g = snap.vertex[0], snap.goal[0]
        mk = self._mask[k, :n]
        np.take(slot.keep, g, axis=0, out=mk)
        dk = self._deciding[k]
        dk[:] = False
        if pending:
            mk[pending] = slot.choice[v[pending]]
            dk[pending] = True
        if self.graph_mode:
            write_nodes(self._obs["nodes"][k : k + 1, :n], snap)
            self._obs["time"][k, :n, 0] = sim.now / slot.duration
        else:
            write_flat(self._obs[k : k + 1, :n], self.flat_layout, snap)
        write_state(self._state[k : k + 1], self.state_layout, snap)

    def _uniform(self) -> bool:
        """Whether every position serves a full-size episode (one whole-batch write)."""
        N, V = self.N, self.V
        return all(sl.n == N and sl.m == V for sl in self._slots)

    def _write_all(self) -> None:
        """:meth:`_write` for every episode at once (all of them n = N robots on m = V
        vertices): the same values, one snapshot and one write of the whole batch."""
        slots = self._slots
        sims = [sl.sim for sl in slots]
        first = slots[0]
        snap = Snapshot.take(
            sims,
            self._batch_constants(),
            motion=True,
            knowledge=True,
            sight=first.sight,
            visit_stats=first.visit_stats,
            legs=self._legs,
        )
        v, g = snap.vertex, snap.goal
        self._time[:] = snap.now
        keep, choice = first.keep, first.choice
        uniform_tables = all(sl.key == first.key for sl in slots)  # one map entry
        ks, rs = [], []
        for k, sim in enumerate(sims):  # the deciding robots
            for i in sim.pending:
                ks.append(k)
                rs.append(i)
        if uniform_tables:
            np.take(keep, g, axis=0, out=self._mask)
            if ks:
                self._mask[ks, rs] = choice[v[ks, rs]]
        else:
            for k, sl in enumerate(slots):
                np.take(sl.keep, g[k], axis=0, out=self._mask[k])
                pend = sims[k].pending
                if pend:
                    self._mask[k, pend] = sl.choice[v[k, pend]]
        self._deciding[:] = False
        if ks:
            self._deciding[ks, rs] = True
        if self.graph_mode:
            write_nodes(self._obs["nodes"], snap)
            self._obs["time"][:, :, 0] = (snap.now / snap.duration)[:, None]
        else:
            write_flat(self._obs, self.flat_layout, snap)
        write_state(self._state, self.state_layout, snap)

    def _batch_constants(self) -> Constants:
        """The encoder's constants of the episodes now served (remade when a slot changes)."""
        key = tuple(id(sl) for sl in self._slots)
        if self._consts is None or self._consts[0] != key:
            configs = [sl.env.config for sl in self._slots]
            self._consts = (key, Constants.of_configs(configs))
        return self._consts[1]

    def _out_obs(self, force_copy: bool = False) -> dict:
        cp = self.copy or force_copy
        if self.graph_mode:
            o = {key: (buf.copy() if cp else buf) for key, buf in self._obs.items()}
        else:
            o = self._obs.copy() if cp else self._obs
        return {
            "observation": o,
            "action_mask": self._mask.copy() if cp else self._mask,
            "deciding": self._deciding.copy() if cp else self._deciding,
            "robot_mask": self._robot_mask.copy() if cp else self._robot_mask,
            "state": self._state.copy() if cp else self._state,
        }

    def _eager_info(self) -> dict[str, np.ndarray]:
        return {"time": self._time.copy(), "elapsed": self._elapsed.copy()}

    def _team_arrays(self, which, fill: bool = False) -> dict[str, np.ndarray]:
        """The numeric team metrics of the episodes ``which`` as (B,) arrays (``UNDEFINED``
        elsewhere)."""
        out: dict[str, np.ndarray] = {}
        B = self.num_envs
        for k in which:
            for key, v in info_scalars(self._slots[k].env.metrics()).items():
                arr = out.get(key)
                if arr is None:
                    arr = out[key] = np.full(B, UNDEFINED)
                arr[k] = v
        return out


def make_batch(
    map: Any = "office", num_envs: int = 1, *, maps: list | Callable | None = None, **options: Any
) -> PatrolBatchEnv:
    """``num_envs`` patrol episodes stepped together (:class:`PatrolBatchEnv`).

    ``map`` and ``options`` as for :func:`patrol_env.make`; ``maps=[...]`` (entries: a map or
    ``(map, n_robots)``) draws each episode's map and team size (module docstring);
    ``autoreset_mode`` ("same_step" or "disabled"), ``copy`` (False: the returned arrays are
    the env's buffers, overwritten by the next step) and ``max_robots``.  Each argument is
    checked by its rule in :mod:`patrol_env.validate` (``num_envs`` in [1, MAX_NUM_ENVS],
    ``max_robots`` in [1, MAX_ROBOTS], ``copy`` True or False, the buffers at most
    MAX_BATCH_BYTES) and refused with an ``InputError`` naming it.
    """
    return PatrolBatchEnv(map, num_envs, maps=maps, **options)
