"""Evaluate a trained model on the baselines' summary metrics and compare it with baselines.

::

    from agents.evaluate import compare, comparison_table, evaluate
    summaries = evaluate("runs/office4", seeds=[0, 1, 2])         # like patrol_env.rollout
    results = compare("runs/office4", seeds=[0, 1, 2], baselines=["RAND", "CR"], best=True)
    print(comparison_table(results))

The env is rebuilt from the ``env_config.json`` saved beside the model (same map, team,
duration, sensing, action mode...); keyword overrides change PatrolConfig fields (e.g.
``duration=3600.0``).  :func:`evaluation_config` resolves the setup: on another map the map's
own start vertices and anomalies, and the model's training faults only when asked for; the
model reads the honest observation (``obs_knowledge="channels"``) unless ``obs_knowledge`` is
given, or the model reads the visit statistics (which only the oracle observation has).  A baseline that cannot be imported (not written yet) is skipped and
listed under ``results.missing``; results are computed, never hard-coded.
"""

from __future__ import annotations

import math
from typing import Any

import patrol_env
from agents.model_files import read_meta_file
from agents.policy import load_policy, model_label, model_paths, read_meta
from patrol_env.config import PatrolConfig
from patrol_env.intervals import t_interval
from patrol_env.sim.registry import METRICS, RANKABLE, heading

#: the headline metrics of learned policies, in table order (names, units and directions from
#: the metrics registry, :mod:`patrol_env.sim.registry`).  ``time_avg_idleness`` (mean over
#: vertices and time of the instantaneous idleness) cannot be gamed by neglect;
#: ``avg_idleness`` (mean over revisited vertices of their mean interval, the paper's metric)
#: can: a policy that never revisits some vertices scores well on it.
TABLE_METRICS = (
    "time_avg_idleness",
    "avg_idleness",
    "worst_idleness",
    "longest_gap",
    "vertices_not_revisited",
    "f_score",
)
#: metrics that rank algorithms (``metric=``): every registered metric with a direction
RANK_METRICS = RANKABLE
#: the rankable metrics where higher is better
HIGHER_IS_BETTER = frozenset(k for k in RANKABLE if METRICS[k].higher_is_better)
DEFAULT_METRIC = "time_avg_idleness"


def check_metric(metric: str) -> str:
    if metric not in RANK_METRICS:
        raise ValueError(f"metric={metric!r}: must be one of {RANK_METRICS}")
    return metric


def rank_key(metric: str):
    """Sort key of a list of summaries by its mean ``metric`` (best first)."""
    sign = -1.0 if metric in HIGHER_IS_BETTER else 1.0

    def key(summaries: list[dict[str, Any]]) -> float:
        mu = _mean([s.get(metric) for s in summaries])
        return math.inf if math.isinf(mu) or math.isnan(mu) else sign * mu

    return key


def neglect(summaries: list[dict[str, Any]]) -> int:
    """The largest number of vertices left without a revisit in any of the episodes."""
    return max((int(s.get("vertices_not_revisited") or 0) for s in summaries), default=0)


class Results(dict):
    """``{algorithm: [summary per seed]}`` plus ``missing`` (baselines that were skipped),
    ``best`` (the best baseline by ``metric`` when asked for) and ``metric``."""

    def __init__(self) -> None:
        super().__init__()
        self.missing: dict[str, str] = {}
        self.best: str | None = None
        self.metric = DEFAULT_METRIC
        #: the map and config every algorithm ran, and the seeds (set by :func:`compare`)
        self.map: Any = None
        self.config: PatrolConfig | None = None
        self.seeds: tuple[int, ...] = ()
        #: where each setting came from (:class:`EvalSetup`), set by :func:`compare`
        self.setup: EvalSetup | None = None
        #: the model's episodes used deterministic (argmax) actions
        self.deterministic = True
        #: the evaluated model (its directory or .zip)
        self.model_path: str | None = None


#: PatrolConfig fields that inject faults (robot failures, stalls, lost messages): a model
#: trained under them is evaluated without them unless they are asked for
#: (:func:`evaluation_config`)
FAULT_FIELDS = (
    "failures",
    "failure_rate",
    "stall_probability",
    "message_loss",
    "exchange_loss",
    "message_gilbert_elliott",
    "exchange_gilbert_elliott",
)


class EvalSetup:
    """What :func:`evaluation_config` resolved: ``map`` and ``config``, ``sources`` (field ->
    "model", "command line" or "the map's rule"), ``held_back`` (the model's training faults
    that were not applied: field -> value) and ``training_map`` (the map in the model's saved
    config)."""

    def __init__(self, map, config, sources, held_back, training_map) -> None:
        self.map, self.config, self.sources = map, config, sources
        self.held_back, self.training_map = held_back, training_map


def evaluation_config(
    model_path: str, map: Any = None, training_faults: bool = False, **overrides: Any
) -> EvalSetup:
    """The setup an evaluation of ``model_path`` runs: the model's saved config
    (:func:`eval_config`) with ``overrides`` on top, except that

    * on another map or team size, start vertices (and, on another map, anomalies) follow the
      new map's rule unless given (the saved ones belong to the training map and team);
    * the model's training faults (:data:`FAULT_FIELDS`) are not applied unless
      ``training_faults`` or given in ``overrides``: they are listed in ``held_back``.
    """
    # flat options: the saved config and the overrides are merged in the user's option names
    _, saved = eval_config(model_path)
    given = dict(overrides)
    if map is not None and isinstance(map, str):
        given.setdefault("map", map)
    new_map = "map" in given and str(given["map"]) != str(saved.map)
    rule: set[str] = set()
    if (new_map or given.get("n_robots", saved.n_robots) != saved.n_robots) and (
        "start_vertices" not in given and saved.start_vertices is not None
    ):
        if not isinstance(saved.start_vertices, str):  # "random" stays random
            given["start_vertices"] = None
            rule.add("start_vertices")
    if new_map and "anomalies" not in given and saved.anomalies is not None:
        if not isinstance(saved.anomalies, str):
            given["anomalies"] = None
            rule.add("anomalies")
    default = PatrolConfig()
    held_back = {}
    if not training_faults:
        for k in FAULT_FIELDS:
            if k not in given and getattr(saved, k) != getattr(default, k):
                held_back[k] = getattr(saved, k)
                given[k] = getattr(default, k)
    # the honest observation by default, where the model can read it (module docstring)
    if "obs_knowledge" not in given:
        given["obs_knowledge"] = "team" if saved.obs_visit_stats else "channels"
    given.pop("map", None)  # eval_config takes it as ``map``
    the_map, cfg = eval_config(model_path, map, **given)
    sources = {}
    for f in ("map", "n_robots", "fidelity", "duration", "start_vertices", "anomalies", "noise"):
        sources[f] = (
            "the map's rule"
            if f in rule
            else "command line"
            if f in overrides or (f == "map" and map is not None)
            else "model"
        )
    for k in FAULT_FIELDS:
        sources[k] = "command line" if k in overrides else "default" if k in held_back else "model"
    sources["obs_knowledge"] = (
        "command line"
        if "obs_knowledge" in overrides
        else "default (the model reads visit statistics: no honest form)"
        if saved.obs_visit_stats
        else "default"
    )
    return EvalSetup(the_map, cfg, sources, held_back, saved.map)


def eval_config(model_path: str, map: Any = None, **overrides: Any) -> tuple[Any, PatrolConfig]:
    """The map and config a model was trained with, with ``overrides`` applied.

    The training padding of a graph observation (``max_vertices``) is not kept unless given:
    a graph model fits any map size (:func:`agents.policy.fit_graph_policy`), and the
    baselines compared with it run on the same config."""
    meta = read_meta(model_path)
    if not meta:  # the env config is missing: ModelError naming the file it looked for
        read_meta_file(model_paths(model_path)[1])
    cfg = PatrolConfig.from_dict(meta["patrol_config"])
    if map is not None and isinstance(map, str):
        overrides.setdefault("map", map)
    if cfg.env.observation.mode == "graph":
        overrides.setdefault("max_vertices", None)
    cfg = cfg.replace(**overrides)
    return (map if map is not None else cfg.world.map), cfg


def evaluate(
    model_path: str,
    map: Any = None,
    seeds: list[int] | tuple[int, ...] = (0,),
    deterministic: bool = True,
    name: str | None = None,
    training_faults: bool = False,
    **overrides: Any,
) -> list[dict[str, Any]]:
    """Run the model on the training env (or ``map`` / ``overrides``, as resolved by
    :func:`evaluation_config`) once per seed (``name``: the summaries' algorithm name, default
    :func:`agents.policy.model_label`).

    Returns one :func:`patrol_env.rollout` summary per seed (the baselines' metrics).
    """
    setup = evaluation_config(model_path, map, training_faults=training_faults, **overrides)
    return run_model(
        model_path, setup.map, setup.config, seeds, deterministic=deterministic, name=name
    )


def run_model(
    model_path: str,
    map: Any,
    config: PatrolConfig,
    seeds: list[int] | tuple[int, ...],
    deterministic: bool = True,
    name: str | None = None,
    bar: Any = None,
) -> list[dict[str, Any]]:
    """Summaries of the model on ``map`` with ``config``, one per seed (``bar``: a tqdm bar
    advanced once per episode)."""
    policy = load_policy("ppo", model_path, name=name, deterministic=deterministic)
    env = patrol_env.make(
        map, config=config.replace(action_mode=policy.action_mode, **policy.env_options)
    )
    return _episodes(env, policy, seeds, bar)


def evaluate_baseline(
    name: str, map: Any, config: PatrolConfig, seeds: list[int] | tuple[int, ...], bar: Any = None
) -> list[dict[str, Any]]:
    """Summaries of baseline ``name`` on ``map`` with ``config`` (its own action mode)."""
    import baselines

    policy = baselines.make(name)
    env = patrol_env.make(map, config=config.replace(action_mode=policy.action_mode))
    return _episodes(env, policy, seeds, bar)


class _LazyBar:
    """A tqdm bar over the episodes (stderr) that appears at its first use, once the model has
    loaded and its env is built, so that a model that fails to load prints its error alone."""

    def __init__(self, total: int) -> None:
        self.total, self.bar = total, None

    def _get(self):
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, desc="evaluating", unit="episode", dynamic_ncols=True)
        return self.bar

    def set_postfix_str(self, text: str, refresh: bool = True) -> None:
        self._get().set_postfix_str(text, refresh=refresh)

    def update(self, n: int = 1) -> None:
        self._get().update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _episodes(env, policy, seeds, bar) -> list[dict[str, Any]]:
    out = []
    for s in seeds:
        if bar is not None:
            bar.set_postfix_str(f"{getattr(policy, 'name', '')} seed {int(s)}", refresh=False)
        out.append(patrol_env.rollout(env, policy, seed=int(s)))
        if bar is not None:
            bar.update(1)
    return out


def compare(
    model_path: str,
    map: Any = None,
    seeds: list[int] | tuple[int, ...] = (0, 1, 2),
    baselines: list[str] | tuple[str, ...] = ("RAND", "CR"),
    best: bool = False,
    metric: str = DEFAULT_METRIC,
    name: str | None = None,
    deterministic: bool = True,
    training_faults: bool = False,
    progress: bool = False,
    **overrides: Any,
) -> Results:
    """The model and the named baselines on the same env and seeds.

    The setup is :func:`evaluation_config`'s (``results.setup`` says where each setting came
    from): the model's training faults apply only with ``training_faults=True`` or when given
    in ``overrides``.  ``best=True`` also runs the other classic algorithms
    (``baselines.ALGORITHMS``) and keeps the best one by mean ``metric`` (default
    time-averaged idleness; its name is ``results.best``).  The model's row is ``name``
    (default :func:`agents.policy.model_label`, e.g. ``"MAPPO mappo_cumberland"``).  Baselines
    that cannot be imported are skipped and listed in ``results.missing`` with the reason.
    ``progress``: a tqdm bar (stderr) over the episodes.
    """
    import baselines as B

    check_metric(metric)
    setup = evaluation_config(model_path, map, training_faults=training_faults, **overrides)
    the_map, cfg = setup.map, setup.config
    out = Results()
    out.map, out.config, out.seeds = the_map, cfg, tuple(int(s) for s in seeds)
    out.setup, out.deterministic, out.model_path = setup, deterministic, model_path
    if name is None:
        name = model_label(model_path, read_meta(model_path))
    names = list(dict.fromkeys(n.upper() for n in baselines))
    others = [n for n in B.ALGORITHMS if n not in names] if best else []
    bar = None
    if progress:
        bar = _LazyBar((1 + len(dict.fromkeys(names + others))) * len(seeds))
    try:
        out[name] = run_model(
            model_path, the_map, cfg, seeds, deterministic=deterministic, name=name, bar=bar
        )
        extra: dict[str, list[dict[str, Any]]] = {}
        for n in names + others:
            try:
                res = evaluate_baseline(n, the_map, cfg, seeds, bar=bar)
            except (ImportError, AttributeError) as e:  # a baseline module not written yet
                out.missing[n] = f"{type(e).__name__}: {e}"
                continue
            (out if n in names else extra)[n] = res
    finally:
        if bar is not None:
            bar.close()
    out.best, out.metric = None, metric
    pool = {**{n: out[n] for n in names if n in out}, **extra}
    if best and pool:
        key = rank_key(metric)
        out.best = min(pool, key=lambda k: key(pool[k]))
        if out.best not in out:
            out[out.best] = pool[out.best]
    return out


def evaluation_setup(results: Results) -> list[tuple[str, str, str]]:
    """(label, value, source) lines of the setup every algorithm of ``results`` ran: map,
    robots, fidelity, duration, start vertices, anomalies, noise, faults, seeds and the model's
    actions; the source says whether a setting is the model's saved config ("model"), the
    caller's ("command line"), the map's rule or a default (start vertices and anomalies are
    resolved when the config leaves them to the map's rule)."""
    from patrol_env.maps import resolve_map
    from patrol_env.sim.placement import default_anomalies, default_start_vertices

    # flat options: the lines show the config as the user wrote it, each by its option name
    cfg = getattr(results, "config", None)
    if cfg is None:
        return []
    setup = results.setup
    src = dict(setup.sources) if setup is not None else {}
    graph = resolve_map(results.map)

    def ids(vs) -> str:
        return ",".join(str(int(v)) for v in vs)

    def origin(field: str) -> str:
        s = src.get(field, "")
        if s == "the map's rule" and setup is not None:
            return f"the map's rule (the model's were for {setup.training_map}, {field} not given)"
        return s

    if cfg.start_vertices is None:
        starts = f"{ids(default_start_vertices(graph, cfg.n_robots))} (the map's rule)"
    elif isinstance(cfg.start_vertices, str):
        starts = f"{cfg.start_vertices} (drawn per episode)"
    else:
        starts = ids(cfg.start_vertices)
    if cfg.anomalies is None:
        anomalies = f"{ids(default_anomalies(graph))} (the map's rule)"
    elif isinstance(cfg.anomalies, str):
        anomalies = f"{cfg.anomalies} (drawn per episode)"
    else:
        anomalies = ids(cfg.anomalies) or "none"
    default = PatrolConfig()
    faults = [
        f"{k}={_short(getattr(cfg, k))}"
        for k in FAULT_FIELDS
        if getattr(cfg, k) != getattr(default, k)
    ]
    fault_src = sorted(
        {src.get(k, "model") for k in FAULT_FIELDS if getattr(cfg, k) != getattr(default, k)}
    )
    held = setup.held_back if setup is not None else {}
    if held:
        kept = ", ".join(f"{k}={_short(v)}" for k, v in held.items())
        held_note = (
            f"the model's training faults ({kept}) not applied: --training-faults applies them"
        )
    else:
        held_note = "" if faults else "none in the model's config or given"
    seeds = results.seeds
    lines = [
        ("map", f"{cfg.map} ({graph.n_vertices} vertices)", origin("map")),
        ("robots", str(cfg.n_robots), origin("n_robots")),
        ("fidelity", cfg.fidelity, origin("fidelity")),
        ("duration", f"{cfg.duration:g} s", origin("duration")),
        ("start vertices", starts, origin("start_vertices")),
        ("anomalies", anomalies, origin("anomalies")),
        ("noise", f"{cfg.noise:g}", origin("noise")),
        (
            "observation",
            "honest (obs_knowledge=channels: what the messages and sight tell a robot)"
            if cfg.obs_knowledge == "channels"
            else "oracle (obs_knowledge=team: the simulator's team-wide state)",
            origin("obs_knowledge"),
        ),
        (
            "faults",
            ", ".join(faults) if faults else "none (fault-free)",
            "; ".join(x for x in (", ".join(fault_src), held_note) if x),
        ),
        ("seeds", f"{ids(seeds)} ({len(seeds)} seed{'s' if len(seeds) != 1 else ''})", ""),
        (
            "model actions",
            "deterministic (the most probable action)"
            if results.deterministic
            else "stochastic (sampled, seeded)",
            "",
        ),
    ]
    return lines


def _short(v: Any) -> str:
    if isinstance(v, tuple):
        inner = ",".join(
            ":".join(f"{x:g}" for x in t) if isinstance(t, tuple) else f"{t:g}" for t in v
        )
        return inner or "()"
    return f"{v:g}" if isinstance(v, float) else str(v)


def _mean(values: list[Any]) -> float:
    vals = [float(v) for v in values if v is not None]
    return sum(vals) / len(vals) if vals else math.inf


def comparison_table(
    results: dict[str, list[dict[str, Any]]],
    metrics: tuple[str, ...] = TABLE_METRICS,
    metric: str | None = None,
) -> str:
    """A plain-text table: one row per algorithm, ranked by mean ``metric`` (default: the
    results' own, else time-averaged idleness), with the mean ± the half-width of its 95 %
    Student-t interval over seeds of each metric (:func:`patrol_env.intervals.t_interval`,
    the study reports' intervals; headings with units from the metrics registry).

    When a policy left some vertex without a revisit in some episode, a ``warning`` column
    says so on its row: its ``avg_idleness`` and ``worst_idleness`` ignore those vertices.
    """
    metric = check_metric(metric or getattr(results, "metric", DEFAULT_METRIC))
    key = rank_key(metric)
    order = sorted(results, key=lambda a: key(results[a]))
    warned = {a: neglect(results[a]) for a in order}
    head = ["rank", "algorithm", "seeds", *(heading(k) for k in metrics)]
    if any(warned.values()):
        head.append("warning")
    rows = []
    for rank, alg in enumerate(order, 1):
        summaries = results[alg]
        cells = [str(rank), alg, str(len(summaries))]
        for k in metrics:
            vals = [s.get(k) for s in summaries]
            mu, half, _ = t_interval(vals)
            cells.append(
                "-" if mu is None else f"{mu:.4g} ± {'n/a' if half is None else f'{half:.2g}'}"
            )
        if any(warned.values()):
            k = warned[alg]
            cells.append(f"NEGLECT: {k} vertices never revisited" if k else "")
        rows.append(cells)
    widths = [max(len(r[c]) for r in [head, *rows]) for c in range(len(head))]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.append(
        "cells: mean ± half-width of its 95 % Student-t interval over the seeds, as in study "
        "reports (n/a for one seed)"
    )
    lines.append(
        f"ranked by {metric} ({'higher' if metric in HIGHER_IS_BETTER else 'lower'} is better)"
    )
    best = getattr(results, "best", None)
    if best:
        lines.append(f"best baseline by {getattr(results, 'metric', metric)}: {best}")
    for n, why in getattr(results, "missing", {}).items():
        lines.append(f"skipped {n}: {why}")
    return "\n".join(lines)
