"""The definition of a study: a validated grid of episodes, and the jobs it expands to.

A :class:`StudySpec` is a grid over algorithms x seeds x any :class:`~patrol_env.config.PatrolConfig`
field (``map``, ``noise``, ``n_robots``, ``comm_range``, ...), plus fixed config overrides and
per-algorithm parameters.  It comes from Python, a TOML file (:func:`load_toml`) or a named
preset (:func:`preset`)::

    spec = StudySpec(name="small", algorithms=("RAND", "CR"), seeds=(0, 1),
                     grid={"noise": (0.0, 0.1)}, config={"duration": 600.0})
    jobs = spec.jobs()          # every check passes here or a StudyError is raised

Each :class:`Job` is one episode ``(map, config, algorithm, params, seed)``; its ``job_id`` is
a stable hash of the canonical JSON of those values (the map by content, not by path), so the
same episode always has the same id and a re-run study skips what is already stored.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from patrol_env import validate
from patrol_env.config import PatrolConfig
from patrol_env.config_legacy import RENAMED
from patrol_env.maps import BUILTIN_MAPS, MapError, locate_map, resolve_map

#: fields a study may not set: recording is the runner's job, the action mode the algorithm's
RESERVED_FIELDS = ("record_series", "record_trajectories", "action_mode")
CONFIG_FIELDS = tuple(f.name for f in fields(PatrolConfig) if f.name not in RESERVED_FIELDS)
_FLOAT_FIELDS = frozenset(
    f.name for f in fields(PatrolConfig) if f.type in ("float", "float | None")
)

#: the reference study of docs/study.md, The reference preset (on the packaged cumberland map
#: unless a map is given); it runs the mechanisms of the reference ROS simulator
#: (``fidelity="ros"``, docs/model.md, Fidelity).  comm_range and
#: comm_timeout come from the preset (5 m / 30 s under graph and ros, 4 m / 5 s under fork),
#: so ``--set fidelity=fork`` runs the fork's exchanges
REFERENCE = {
    "fidelity": "ros",
    "n_robots": 8,
    "start_vertices": (30, 0, 12, 22, 33, 4, 26, 6),
    "anomalies": (30,),
    "duration": 3600.0,
}
REFERENCE_NOISE = (0.0, 0.05, 0.10, 0.20)
#: the demo's preferred algorithms; those not importable yet are left out
DEMO_ALGORITHMS = ("RAND", "CR", "SEBS", "CGG")
#: the perception study (docs/perception.md, The study): idleness-only against belief-aware
#: policies and latent-inhibition teams, static vs moving anomaly, noise 0-20 %
PERCEPTION_ALGORITHMS = ("CR", "HPCC", "SEBS", "PHPCC", "LIH", "LIL", "LIM")
PERCEPTION_GRID = {"noise": (0.0, 0.10, 0.20), "anomaly_move_rate": (0.0, 6.0)}
#: the resilience study (docs/study.md, The resilience preset): the reference mechanisms
#: (fidelity "ros": coordination messages on the agent-loop channel) with 6 robots for 30 min
RESILIENCE = {"fidelity": "ros", "n_robots": 6, "duration": 1800.0}
#: robot_2 fails at 300 s, robot_4 at 1100 s (0-based robot ids, failure_mode "stop")
RESILIENCE_FAILURES = ((300.0, 2), (1100.0, 4))
#: the resilience study's fault conditions: name -> PatrolConfig overrides
RESILIENCE_CONDITIONS = {
    "none": {},
    "failures": {"failures": RESILIENCE_FAILURES},
    "loss_0.5": {"message_loss": 0.5, "exchange_loss": 0.5},
    "loss_0.9": {"message_loss": 0.9, "exchange_loss": 0.9},
    "both": {"failures": RESILIENCE_FAILURES, "message_loss": 0.9, "exchange_loss": 0.9},
}


class StudyError(ValueError):
    """An invalid study definition (raised before any episode runs)."""


def canonical_json(obj: Any) -> str:
    """Sorted-key, compact JSON: the same value always gives the same text."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


#: fields that only the navground body backend reads (left out of event-simulator job keys)
_BODY_FIELDS = ("backend", "local_planner")
#: options at the value they had before the field existed: left out of a job's key, so the
#: ids of stored jobs do not change
_NEW_AT_FORMER = (
    ("obs_knowledge", "team"),
    ("lane_widths", "chord"),
    ("head_on_avoidance", "none"),
    ("reward_interval_weight", 0.0),
)
#: today's name -> the name a job's id was computed with (the renamed options)
_STORED_NAMES = {new: old for old, new in RENAMED.items()}


def _canon_config(cfg: dict[str, Any]) -> dict[str, Any]:
    """Normalise numbers so ``3600`` and ``3600.0`` give the same job (float-typed fields);
    drop the recording flags (the runner sets them; they do not change the episode);
    ``invalid_action`` enters as one fixed value, its former default "raise", whatever it is
    (it changes no episode whose actions are valid), so the jobs stored under that default
    keep their ids; likewise the body backend's fields (:data:`_BODY_FIELDS`) enter only under
    ``backend="navground"``, so event-simulator jobs keep the ids they had before those fields
    existed.  ``obs_knowledge`` stays in the stored config, so the results say which
    observation a learned model read (:attr:`Job.key` leaves out its value "team")."""
    out = {}
    events = cfg.get("backend", "events") == "events"
    for k, v in cfg.items():
        if k in ("record_series", "record_trajectories"):
            continue
        if events and k in _BODY_FIELDS:  # the event simulator's episodes, as stored before
            continue
        if k == "invalid_action":
            v = "raise"
        if k in _FLOAT_FIELDS and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        out[k] = list(v) if isinstance(v, tuple) else v
    return out


def map_identity(spec: str) -> str:
    """``builtin:NAME``, or ``file:`` + SHA-256 of the file's bytes: the same map under another
    path or name is the same map (jobs store resolved start vertices, so the poses file that
    the default rule reads beside the map does not enter the identity)."""
    if spec in BUILTIN_MAPS:
        return f"builtin:{spec}"
    return f"file:{hashlib.sha256(locate_map(spec).read_bytes()).hexdigest()[:24]}"


@dataclass(frozen=True)
class Job:
    """One episode of a study.  ``config`` holds every PatrolConfig field (start vertices and
    anomalies resolved, action mode set by the algorithm); ``record_routes`` asks the runner to
    keep the robots' trajectories."""

    map: str
    config: dict[str, Any]
    algorithm: str
    params: dict[str, Any]
    seed: int
    map_id: str
    record_routes: bool = False
    algorithm_id: str | None = None
    #: the name of the study condition the run belongs to (None: the study has no conditions)
    condition: str | None = None
    #: the name the results show for the algorithm (a learned model's short name,
    #: :func:`patrol_env.policies.model_labels`; None: ``algorithm``); not part of the key
    label: str | None = None

    @property
    def key(self) -> dict[str, Any]:
        """The values that identify the episode (the map and a learned model by content; the
        condition name only when there is one, so runs of studies without conditions keep
        their ids)."""
        # options renamed since (config_legacy.RENAMED) enter under the name they were
        # stored with, so the ids of stored jobs do not change; ``obs_knowledge`` enters only
        # when it is not "team", the observation there was before the field existed (the
        # honest observation changes a learned policy's episode, never a scripted one's), and
        # ``lane_widths`` only when it is not "chord", the single-lane classes there were;
        # ``head_on_avoidance`` only when it is not "none", the meeting rule there was, and
        # ``reward_interval_weight`` only when it is not 0, the reward there was
        cfg = {
            _STORED_NAMES.get(k, k): v
            for k, v in self.config.items()
            if k != "map" and (k, v) not in _NEW_AT_FORMER
        }
        key = {
            "map": self.map_id,
            "config": cfg,
            "algorithm": self.algorithm_id or self.algorithm,
            "params": self.params,
            "seed": self.seed,
        }
        if self.condition is not None:
            key["condition"] = self.condition
        return key

    @property
    def job_id(self) -> str:
        """A stable 20-hex-digit hash of :attr:`key` as canonical JSON."""
        return hashlib.sha256(canonical_json(self.key).encode()).hexdigest()[:20]


def model_identity(alg: str) -> str:
    """``KIND:`` + SHA-256 of a learned model: the file, or for a training directory its
    ``model.zip`` and ``env_config.json`` (all ``.zip``/``.json`` files when those are absent)."""
    kind, path = alg.split(":", 1)
    p = Path(path)
    h = hashlib.sha256()
    if p.is_dir():
        files = [p / n for n in ("model.zip", "env_config.json") if (p / n).is_file()]
        files = files or sorted(f for f in p.rglob("*") if f.suffix in (".zip", ".json"))
        for f in files:
            h.update(str(f.relative_to(p)).encode() + b"\0" + f.read_bytes())
    else:
        h.update(p.read_bytes())
    return f"{kind.lower()}:{h.hexdigest()[:24]}"


def _tuple(values: Any, what: str) -> tuple:
    if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        values = (values,)
    out = tuple(tuple(v) if isinstance(v, list) else v for v in values)
    if not out:
        raise StudyError(f"{what}: needs at least one value")
    if len(set(map(repr, out))) != len(out):
        raise StudyError(f"{what}: duplicate values in {list(out)}")
    return out


MAX_SEEDS, MAX_JOBS = validate.MAX_SEEDS, validate.MAX_JOBS
#: steps of the first episode that a study's validation runs per algorithm, map and team size
PROBE_STEPS = 25
_show = validate.show


def _table(value: Any, what: str) -> dict:
    """A study file's table (a dict), else StudyError naming the key."""
    if not isinstance(value, Mapping):
        raise StudyError(f"{what} = {_show(value)}: must be a table (key = value pairs)")
    return dict(value)


def _seeds(values: Any, what: str) -> tuple[int, ...]:
    """Seeds by the one seed rule (patrol_env.validate.seed), at most MAX_SEEDS."""
    if isinstance(values, (list, tuple)) and len(values) > MAX_SEEDS:
        raise StudyError(f"{what}: {len(values)} seeds, more than MAX_SEEDS = {MAX_SEEDS}")
    seeds = _tuple(values, what)
    try:
        return tuple(validate.seed(s, f"{what} entry") for s in seeds)
    except validate.InputError as e:
        raise StudyError(str(e)) from None


def _is_model(alg: str) -> bool:
    return ":" in alg


def _check_algorithm(alg: str) -> None:
    import baselines

    if not isinstance(alg, str) or not alg:
        raise StudyError(f"algorithm {alg!r}: must be a non-empty string")
    if _is_model(alg):
        kind, path = alg.split(":", 1)
        if not kind or not Path(path).exists():
            raise StudyError(f"algorithm {alg!r}: expected KIND:PATH of an existing model file")
        return
    if alg.upper() not in baselines.registered():
        raise StudyError(
            f"unknown algorithm {alg!r}{baselines.did_you_mean(alg)} (known: "
            f"{', '.join(baselines.registered())} or KIND:PATH of a learned model)"
        )


def _check_map(spec: Any) -> None:
    if not isinstance(spec, str):
        raise StudyError(
            f"unknown map {spec!r}: a map is a built-in name, a .graph path or the "
            f"name of a .graph file in the map folders"
        )
    if spec not in BUILTIN_MAPS:
        try:
            locate_map(spec)
        except MapError as exc:
            raise StudyError(f"unknown map: {exc}") from None


@dataclass(frozen=True)
class StudySpec:
    """A study: every combination of ``grid`` values x ``algorithms`` x ``seeds``.

    name: label stored with the results.
    algorithms: baseline names (``baselines.ALGORITHMS``) or ``KIND:PATH`` learned models.
    seeds: episode seeds (each algorithm sees the same seeds).
    grid: PatrolConfig field -> values to vary (``map`` and ``noise`` included).
    config: PatrolConfig field -> fixed value for every run.
    params: algorithm -> its parameter overrides.
    trajectory_seeds: runs with these seeds keep their trajectories (for the trajectory plot).
    conditions: condition name -> PatrolConfig overrides, a grid axis of named override sets
        (every grid point runs under every condition; the name enters the job key and the
        results' ``condition`` column; docs/study.md, The resilience preset).
    """

    name: str = "study"
    algorithms: tuple[str, ...] = ("RAND",)
    seeds: tuple[int, ...] = (0,)
    grid: dict[str, tuple] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    params: dict[str, dict[str, Any]] = field(default_factory=dict)
    trajectory_seeds: tuple[int, ...] = (0,)
    conditions: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.name, str) or not self.name.strip():
            raise StudyError(f"study name {self.name!r}: must be a non-empty string")
        algs = _tuple(self.algorithms, "algorithms")
        for alg in algs:
            _check_algorithm(alg)
        # baselines by their registry name (case-insensitive lookup, one spelling per job id)
        set_(
            self,
            "algorithms",
            _tuple(tuple(a if _is_model(a) else a.upper() for a in algs), "algorithms"),
        )
        set_(self, "seeds", _seeds(self.seeds, "seeds"))
        traj = self.trajectory_seeds
        set_(self, "trajectory_seeds", _seeds(traj, "trajectory_seeds") if traj else ())
        grid = {
            k: _tuple(v, f"grid.{k}") for k, v in _modern(_table(self.grid, "grid"), "grid").items()
        }
        given = _modern(_table(self.config, "config"))
        grid.setdefault("map", (given.get("map", "office"),))
        config = {k: v for k, v in given.items() if k != "map"}
        for k in list(grid) + list(config):
            if k in RESERVED_FIELDS:
                raise StudyError(f"config field {k!r} is set by the study runner, not the study")
            if k not in CONFIG_FIELDS:
                raise StudyError(f"unknown config field {k!r}; known: {', '.join(CONFIG_FIELDS)}")
        both = sorted(set(grid) & set(config))
        if both:
            raise StudyError(f"field(s) {both} are both fixed (config) and varied (grid)")
        for m in grid["map"]:
            _check_map(m)
        set_(self, "grid", grid)
        set_(self, "config", config)
        set_(self, "conditions", _check_conditions(self.conditions, grid, config))
        params = {
            (str(a) if _is_model(str(a)) else str(a).upper()): _table(p, f"params.{a}")
            for a, p in _table(self.params, "params").items()
        }
        extra = sorted(set(params) - set(self.algorithms))
        if extra:
            raise StudyError(f"params given for algorithm(s) {extra} not in the study")
        for alg, p in params.items():  # stored with every run, as JSON
            for k, v in p.items():
                try:
                    canonical_json(v)
                except (ValueError, TypeError):
                    raise StudyError(
                        f"params.{alg}.{k} = {_show(v)}: a study stores its parameters as "
                        f"JSON (numbers without inf or nan, strings, booleans, lists, tables)"
                    ) from None
        set_(self, "params", params)
        if self.n_jobs > MAX_JOBS:
            raise StudyError(
                f"the study has {self.n_jobs} jobs, more than MAX_JOBS = {MAX_JOBS}: use "
                f"fewer seeds, grid values or algorithms"
            )
        for combo in self.combinations():
            try:
                PatrolConfig(**combo)
            except (ValueError, TypeError) as e:
                raise StudyError(f"invalid configuration {combo}: {e}") from None

    # ---- expansion ------------------------------------------------------------------------
    def points(self) -> list[tuple[str | None, dict[str, Any]]]:
        """Every (condition name, PatrolConfig keyword dict) of the study: each grid point
        (fixed config included) under each condition's overrides (condition None when the
        study has no conditions)."""
        keys = list(self.grid)
        conds = list(self.conditions.items()) or [(None, {})]
        return [
            (name, {**self.config, **dict(zip(keys, vals)), **over})
            for vals in itertools.product(*(self.grid[k] for k in keys))
            for name, over in conds
        ]

    def combinations(self) -> list[dict[str, Any]]:
        """Every grid point (under every condition) as a PatrolConfig keyword dict."""
        return [combo for _, combo in self.points()]

    @property
    def n_jobs(self) -> int:
        """Number of episodes: grid points x conditions x algorithms x seeds."""
        return (
            math.prod(len(v) for v in self.grid.values())
            * max(1, len(self.conditions))
            * len(self.algorithms)
            * len(self.seeds)
        )

    def jobs(self) -> list[Job]:
        """Every episode, seeds outermost (a partial study covers every algorithm and grid
        point).  Loads each map and builds each policy once, so a bad vertex id, an algorithm
        that does not import or a bad parameter raises :class:`StudyError` here."""
        from patrol_env.policies import model_labels, resolve_policy
        from patrol_env.sim.placement import default_anomalies, default_start_vertices

        modes, ids, needs, trained, policies = {}, {}, {}, {}, {}
        labels: dict[str, str] = {}
        for alg in self.algorithms:
            ids[alg] = model_identity(alg) if _is_model(alg) else None
            try:
                policy = resolve_policy(alg, **self.params.get(alg, {}))
            except Exception as e:  # import errors, unknown params, unreadable models
                raise StudyError(
                    f"algorithm {alg!r} cannot be built: {type(e).__name__}: {e}"
                ) from None
            policies[alg] = policy
            modes[alg] = getattr(policy, "action_mode", "neighbors")
            if _is_model(alg) and "name" in self.params.get(alg, {}):
                labels[alg] = str(policy.name)
            # PatrolConfig fields the policy needs to run (a graph model: obs_mode="graph" and
            # its max_vertices); observation fields only, so the study's dynamics stay its own
            needs[alg] = dict(getattr(policy, "env_options", {}) or {})
            # a learned model's training observation (obs_knowledge), where the study does not
            # ask for one itself
            trained[alg] = dict(getattr(policy, "trained_options", {}) or {})
        models = [a for a in self.algorithms if _is_model(a) and a not in labels]
        labels.update(zip(models, model_labels(models)))
        points = []
        graphs: dict[str, Any] = {}
        for cond, combo in self.points():
            m = combo["map"]
            if m not in graphs:
                graphs[m] = (resolve_map(m), map_identity(m))
            g, mid = graphs[m]
            cfg = PatrolConfig(**combo)
            world = cfg.world
            if world.start_vertices is None:
                cfg = cfg.replace(start_vertices=default_start_vertices(g, world.n_robots))
            if world.anomalies.vertices is None:
                cfg = cfg.replace(anomalies=default_anomalies(g))
            try:
                cfg.check_against(g.n_vertices, m)
            except ValueError as e:
                raise StudyError(str(e)) from None
            points.append((m, mid, cfg, g.n_vertices, cond, set(combo)))
        configs: dict[tuple[int, str], PatrolConfig] = {}
        for k, (m, _, cfg, nv, _, asked) in enumerate(points):
            for alg in self.algorithms:
                own = {f: v for f, v in trained[alg].items() if f not in asked}
                try:
                    c = cfg.replace(action_mode=modes[alg], **own, **needs[alg])
                    if needs[alg] or own:
                        c.check_against(nv, m)
                except ValueError as e:
                    raise StudyError(f"algorithm {alg!r} on map {m!r}: {e}") from None
                configs[k, alg] = c
        probed = set()  # given parameters and learned models: checked against each env
        for k, (m, _, cfg, _, _, _) in enumerate(points):
            for alg in self.algorithms:
                if not (self.params.get(alg) or _is_model(alg)):
                    continue
                n_robots = cfg.world.n_robots
                if (alg, m, n_robots) not in probed:
                    probed.add((alg, m, n_robots))
                    self._probe(alg, policies[alg], m, configs[k, alg])
        out = []
        for seed in self.seeds:
            for k, (m, mid, _, _, cond, _) in enumerate(points):
                for alg in self.algorithms:
                    c = _canon_config(configs[k, alg].to_dict())
                    out.append(
                        Job(
                            map=m,
                            config=c,
                            algorithm=alg,
                            params=dict(self.params.get(alg, {})),
                            seed=seed,
                            map_id=mid,
                            record_routes=seed in self.trajectory_seeds,
                            algorithm_id=ids[alg],
                            condition=cond,
                            label=labels.get(alg),
                        )
                    )
        return out

    def _probe(self, alg: str, policy: Any, m: str, cfg: PatrolConfig) -> None:
        """Bind ``policy`` to the env of ``cfg`` as a run does (env and policy reset with the
        study's first seed, then up to ``PROBE_STEPS`` steps): a given parameter the policy
        only checks against the map or team (e.g. ``SEBS.G2``) or first uses in a decision,
        or a learned model that does not fit the env, raises StudyError here, not in every
        run.  (An algorithm with its default parameters is not probed: should it fail, its runs
        are stored as failed, as any run that fails.)"""
        from patrol_env.env import make

        params = self.params.get(alg, {})
        try:
            env = make(m, **{k: v for k, v in cfg.to_dict().items() if k != "map"})
            obs, infos = env.reset(seed=self.seeds[0])
            policy.reset(env, seed=self.seeds[0])
            for _ in range(PROBE_STEPS):
                if not env.agents:
                    break
                obs, _, _, _, infos = env.step(policy.act(obs, infos))
            env.close()
        except Exception as e:  # what a run would store as failed
            with_params = f" with parameters {params}" if params else ""
            raise StudyError(
                f"algorithm {alg!r}{with_params} cannot run on map {m!r} with "
                f"{cfg.world.n_robots} robots: {type(e).__name__}: {e}"
            ) from None

    # ---- serialisation --------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict; :meth:`from_dict` rebuilds the same spec."""
        d = dataclasses.asdict(self)
        d["grid"] = {
            k: [list(x) if isinstance(x, tuple) else x for x in v] for k, v in self.grid.items()
        }
        d["config"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.config.items()}
        d["conditions"] = {n: _thaw(o) for n, o in self.conditions.items()}
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any], base: Path | None = None) -> StudySpec:
        """Build from a plain dict (TOML or JSON); ``seeds`` may be a count; relative map paths
        are resolved against ``base`` when given.  Unknown keys raise :class:`StudyError`."""
        data = _table(data, "the study")
        data = _table(data.get("study", data), "study")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise StudyError(f"unknown study key(s) {unknown}; known: {sorted(known)}")
        n = data.get("seeds")
        if validate.is_integer(n):
            if not 1 <= n <= MAX_SEEDS:
                raise StudyError(f"seeds = {n}: a count of seeds must be in [1, {MAX_SEEDS}]")
            data["seeds"] = tuple(range(n))
        grid = _table(data.get("grid", {}), "grid")
        config = _table(data.get("config", {}), "config")
        for d in (grid, config):
            for k, v in list(d.items()):
                if k == "map" and base is not None:
                    d[k] = (
                        [_rebase(x, base) for x in v] if isinstance(v, list) else _rebase(v, base)
                    )
                if k != "map" and isinstance(v, list) and d is config:
                    d[k] = tuple(v)
        data["grid"], data["config"] = grid, config
        if "conditions" in data:
            conditions = _table(data["conditions"], "conditions")
            data["conditions"] = {n: _freeze(o) for n, o in conditions.items()}
        for k in ("algorithms", "seeds", "trajectory_seeds"):
            if k in data and isinstance(data[k], list):
                data[k] = tuple(data[k])
        return cls(**data)


def _freeze(v: Any) -> Any:
    """Lists (JSON/TOML) as tuples, recursively; dicts by value."""
    if isinstance(v, dict):
        return {k: _freeze(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return tuple(_freeze(x) for x in v)
    return v


def _thaw(v: Any) -> Any:
    """Tuples as lists, recursively (JSON-ready)."""
    if isinstance(v, dict):
        return {k: _thaw(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_thaw(x) for x in v]
    return v


def _check_conditions(
    conditions: Any, grid: dict[str, tuple], config: dict[str, Any]
) -> dict[str, dict[str, Any]]:
    """The validated conditions axis: names are non-empty strings, each value a dict of
    PatrolConfig overrides (checked against the fields of PatrolConfig; the values are checked
    with the rest of each combination by PatrolConfig itself) that the grid and the fixed
    config leave alone."""
    if not isinstance(conditions, dict):
        raise StudyError(f"conditions {conditions!r}: must be a table of name -> overrides")
    out = {}
    for name, over in conditions.items():
        if not isinstance(name, str) or not name.strip():
            raise StudyError(f"condition name {name!r}: must be a non-empty string")
        if not isinstance(over, dict):
            raise StudyError(f"condition {name!r}: overrides must be a table, got {over!r}")
        over = _modern(over, f"condition {name!r}")
        for k in over:
            if k in RESERVED_FIELDS or k == "map":
                raise StudyError(f"condition {name!r}: field {k!r} cannot be a condition")
            if k not in CONFIG_FIELDS:
                raise StudyError(
                    f"condition {name!r}: unknown config field {k!r}; known: "
                    f"{', '.join(CONFIG_FIELDS)}"
                )
            if k in grid or k in config:
                raise StudyError(
                    f"condition {name!r}: field {k!r} is also "
                    f"{'varied (grid)' if k in grid else 'fixed (config)'}"
                )
        out[name] = {k: _freeze(v) for k, v in over.items()}
    return out


def _modern(table: dict[str, Any], where: str = "config") -> dict[str, Any]:
    """``table`` with the options of older versions under today's names
    (``config_legacy.RENAMED``); an option given under both names raises StudyError."""
    for old, new in RENAMED.items():
        if old in table and new in table:
            raise StudyError(f"{where}: {old!r} is the former name of {new!r}: give only {new!r}")
    return {RENAMED.get(k, k): v for k, v in table.items()}


def _rebase(spec: Any, base: Path) -> Any:
    if not isinstance(spec, str) or spec in BUILTIN_MAPS or Path(spec).is_absolute():
        return spec
    cand = base / spec
    return str(cand) if cand.exists() else spec


def load_toml(path: str | Path) -> StudySpec:
    """A study from a TOML file (keys at top level or under ``[study]``; see docs/study.md)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise StudyError(f"cannot read study file {str(p)!r}: {e}") from None
    return StudySpec.from_dict(data, base=p.resolve().parent)


def available_algorithms(names: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """The registered baselines (or ``names``) whose module imports now, in registry order."""
    import baselines

    out = []
    for name in names or tuple(baselines.registered()):
        try:
            baselines.policy_class(name)
        except (ImportError, AttributeError, ValueError):
            continue
        out.append(name)
    return tuple(out)


def preset(name: str, **overrides: Any) -> dict[str, Any]:
    """The study dict of a named preset (``reference``, ``demo``, ``perception`` or
    ``resilience``), updated
    by ``overrides`` (e.g. ``map=PATH`` instead of the reference study's cumberland;
    ``map=("office", PATH)`` adds
    cumberland to the perception study); pass it to :meth:`StudySpec.from_dict`."""
    import baselines

    if name == "reference":
        d = {
            "name": "reference",
            "algorithms": tuple(baselines.CLASSIC),
            "seeds": tuple(range(20)),
            "grid": {"noise": REFERENCE_NOISE},
            "config": dict(REFERENCE),
            "trajectory_seeds": (0,),
        }
        overrides.setdefault("map", "cumberland")
    elif name == "demo":
        d = {
            "name": "demo",
            "algorithms": available_algorithms(DEMO_ALGORITHMS) or ("RAND",),
            "seeds": (0, 1, 2),
            "grid": {"noise": (0.0, 0.10)},
            "config": {"n_robots": 8, "duration": 3600.0},
            "trajectory_seeds": (0,),
        }
    elif name == "perception":  # add cumberland with --map office --map PATH (docs/perception.md)
        d = {
            "name": "perception",
            "algorithms": PERCEPTION_ALGORITHMS,
            "seeds": tuple(range(5)),
            "grid": dict(PERCEPTION_GRID),
            "config": {"n_robots": 8, "duration": 3600.0},
            "trajectory_seeds": (0,),
        }
    elif name == "resilience":
        d = {
            "name": "resilience",
            "algorithms": tuple(baselines.CLASSIC),
            "seeds": tuple(range(20)),
            "grid": {},
            "config": dict(RESILIENCE),
            "conditions": {k: dict(v) for k, v in RESILIENCE_CONDITIONS.items()},
            "trajectory_seeds": (0,),
        }
        overrides.setdefault("map", "cumberland")
    else:
        raise StudyError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    if "map" in overrides:
        m = overrides.pop("map")
        d["grid"]["map"] = tuple(m) if isinstance(m, (list, tuple)) else (m,)
    d.update(overrides)
    return d


PRESETS = ("reference", "demo", "perception", "resilience")
