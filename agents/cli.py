"""``patrol-env train`` and ``patrol-env evaluate`` (added by :func:`add_parsers`).

::

    patrol-env train --map office --robots 4 --timesteps 100000 --out runs/office4
    patrol-env evaluate runs/office4 --seeds 3 --baselines RAND,CR
    patrol-env run --alg ppo:runs/office4 --map office --robots 4

Importing this module needs neither torch nor stable-baselines3; the commands do.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from agents.evaluate import RANK_METRICS  # no RL extras needed to import it
from patrol_env.config import FIDELITY_PRESETS, OBS_KNOWLEDGE


def _env_options(args: argparse.Namespace) -> dict[str, Any]:
    opts: dict[str, Any] = {}
    for key in (
        "duration",
        "reward",
        "reward_f_weight",
        "reward_consensus_bonus",
        "idleness_scale",
        "action_mode",
        "fidelity",
    ):
        v = getattr(args, key, None)
        if v is not None:
            opts[key] = v
    if getattr(args, "obs_visit_stats", False):
        opts["obs_visit_stats"] = True
    sv = _start_vertices(getattr(args, "start_vertices", None))
    if sv is not _UNSET:
        opts["start_vertices"] = sv
    from patrol_env.cliargs import ArgumentError, parse_set

    knowledge = getattr(args, "obs_knowledge", None)
    if knowledge is not None:
        opts["obs_knowledge"] = knowledge
    for k, v in parse_set(getattr(args, "set", None)).items():
        if k in opts:
            raise ArgumentError(f"--set {k}=...: {k} is given twice")
        opts[k] = v
    # where learned and scripted policies are compared, the honest observation by default
    opts.setdefault("obs_knowledge", "channels")
    return opts


def _variants(values: list[str] | None) -> tuple[dict[str, Any], ...] | None:
    """--variant "FIELD=VALUE FIELD=VALUE" ...: one dict of PatrolConfig fields per flag."""
    if not values:
        return None
    from patrol_env.cliargs import parse_set

    return tuple(parse_set(v.split(), "--variant") for v in values)


_UNSET = object()


def _start_vertices(text: str | None) -> Any:
    """--start-vertices: ``default`` (None: the map's rule), ``random`` or comma-separated
    vertex ids."""
    from patrol_env.cliargs import parse_ids

    sv = parse_ids(text, "--start-vertices", ("default", "random"))
    if sv is None:
        return _UNSET
    return None if sv == "default" else sv


def _maps(values: str | None) -> list[tuple[str, int]] | None:
    """--maps MAP[:N],MAP[:N]: maps with optional team sizes (default --robots)."""
    from patrol_env.cliargs import split_names

    if not values:
        return None
    out = []
    for v in split_names(values):
        head, sep, tail = v.rpartition(":")
        if sep and tail.isdigit():
            out.append((head, int(tail)))
        else:
            out.append((v, None))
    return out


def _rl_missing(command: str) -> int | None:
    """2 (after printing why) when the RL extras are not installed, else None."""
    from agents.policy import require_rl

    try:
        require_rl()
    except ImportError as e:
        print(f"patrol-env {command}: error: {e}", file=sys.stderr)
        return 2
    return None


def train_config(args: argparse.Namespace):
    """The :class:`agents.train.TrainConfig` of ``patrol-env train``'s flags."""
    from agents.train import TrainConfig

    maps = _maps(args.maps)
    if maps is not None:
        maps = tuple((m, k if k is not None else args.robots) for m, k in maps)
    experimental = {
        k: v
        for k, v in (
            ("sq_weight", args.reward_sq_weight),
            ("visit_bonus", args.reward_visit_bonus),
            ("interval_form", args.reward_interval_form),
            ("interval_target", args.interval_target),
            ("interval_step", args.interval_step),
        )
        if v is not None
    }
    return TrainConfig(
        map=args.map,
        n_robots=args.robots,
        noise=args.noise,
        env_options=_env_options(args),
        attribution=args.attribution,
        time_gamma=args.time_gamma,
        robot_id=args.robot_id,
        average_reward=not args.no_average_reward,
        reward_interval_weight=args.reward_interval_weight,
        experimental=experimental,
        policy=args.policy,
        maps=maps,
        variants=_variants(getattr(args, "variant", None)),
        max_vertices=args.max_vertices,
        init_model=args.init_model,
        timesteps=args.timesteps,
        max_seconds=args.max_minutes * 60.0 if args.max_minutes else None,
        seed=args.seed,
        n_envs=args.n_envs,
        vec_env=args.vec_env,
        checkpoint_every=args.checkpoint_every,
        metric=args.metric,
    )


def cmd_train(args: argparse.Namespace) -> int:
    if (rc := _rl_missing("train")) is not None:
        return rc
    from agents.train import TrainConfigError, train

    try:
        config = train_config(args)
    except TrainConfigError as e:
        print(f"patrol-env train: error: {e}", file=sys.stderr)
        return 2
    res = train(config, args.out, progress=not args.quiet, trust_model=args.trust_model)
    print(
        f"trained {res.timesteps} decisions in {res.wall_time:.1f} s; model {res.model_path};"
        f" env config {res.config_path}"
    )
    if res.last_metrics:
        last = res.last_metrics
        parts = [f"{k} {last[k]:.4g}" for k in last]
        print(
            f"latest training episode (stochastic policy, ranked by {res.metric}): "
            + ", ".join(parts)
        )
        if last.get("vertices_not_revisited", 0) > 0:
            print(
                f"NEGLECT: {int(last['vertices_not_revisited'])} vertices never revisited in "
                f"that episode; avg_idleness and worst_idleness ignore them"
            )
    return 0


def evaluate_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The PatrolConfig fields ``patrol-env evaluate``'s flags set (``--set`` included)."""
    from patrol_env.cliargs import ArgumentError, parse_ids, parse_set

    overrides = {
        k: v
        for k, v in (
            ("duration", args.duration),
            ("noise", args.noise),
            ("n_robots", args.robots),
            ("fidelity", args.fidelity),
            ("obs_knowledge", args.obs_knowledge),
        )
        if v is not None
    }
    sv = parse_ids(args.start_vertices, "--start-vertices", ("default", "random"))
    if sv is not None:
        overrides["start_vertices"] = None if sv == "default" else sv
    an = parse_ids(args.anomalies, "--anomalies", ("default", "random"))
    if an is not None:
        overrides["anomalies"] = None if an == "default" else an
    for k, v in parse_set(args.set).items():
        if k in overrides or (k == "map" and args.map):
            raise ArgumentError(f"--set {k}=...: {k} is given twice")
        overrides[k] = v
    return overrides


def deterministic_note(results) -> str | None:
    """A note when the model's deterministic episodes left vertices never revisited (more
    than its latest training episode did, when that is saved), or its time-averaged idleness
    is over twice that of its latest training episode (stochastic actions): a deterministic
    policy can loop where the sampled one patrols; ``--stochastic`` evaluates as it trained.
    None otherwise (or for stochastic results)."""
    from agents.evaluate import neglect
    from agents.policy import read_meta

    if not getattr(results, "deterministic", False) or not results:
        return None
    name = next(iter(results))
    model = results[name]
    k = neglect(model)
    vals = [s["time_avg_idleness"] for s in model if s.get("time_avg_idleness") is not None]
    mean = sum(vals) / len(vals) if vals else None
    trained = trained_k = None
    path = getattr(results, "model_path", None)
    if path is not None:
        last = read_meta(path).get("last_episode_metrics") or {}
        trained, trained_k = last.get("time_avg_idleness"), last.get("vertices_not_revisited")
    worse = mean is not None and trained is not None and mean > 2.0 * float(trained)
    if trained_k is not None and k <= int(trained_k):
        k = 0  # no more neglect than in training: not the deterministic policy's doing
    if not (k or worse):
        return None
    why = []
    if worse:
        why.append(
            f"time-averaged idleness {mean:.4g} s against {float(trained):.4g} s in its latest "
            "training episode (sampled actions)"
        )
    if k:
        why.append(f"{k} vertices never revisited in some episode")
    return (
        f"note: {name} with deterministic actions: {'; '.join(why)}. A deterministic policy "
        "can loop where the sampled one patrols: try --stochastic (seeded sampling, as in "
        "training)."
    )


def cmd_evaluate(args: argparse.Namespace) -> int:
    if (rc := _rl_missing("evaluate")) is not None:
        return rc
    from agents.evaluate import compare, comparison_table, evaluate, evaluation_setup
    from patrol_env.cliargs import parse_seeds, split_names

    seeds = parse_seeds(args.seeds)
    overrides = evaluate_overrides(args)
    if args.json:
        summaries = evaluate(
            args.model,
            args.map,
            seeds,
            deterministic=not args.stochastic,
            training_faults=args.training_faults,
            **overrides,
        )
        for s in summaries:
            print(json.dumps(s, default=float))
        return 0
    results = compare(
        args.model,
        args.map,
        seeds,
        baselines=split_names(args.baselines or ["RAND,CR"]),
        best=args.best,
        metric=args.metric,
        deterministic=not args.stochastic,
        training_faults=args.training_faults,
        progress=not args.quiet,
        **overrides,
    )
    print(
        "evaluation setup: every algorithm below ran it (source: model = the model's saved "
        "env_config.json)"
    )
    for label, value, source in evaluation_setup(results):
        print(f"  {label:<15} {value:<34} {source}".rstrip())
    print()
    print(comparison_table(results), file=sys.stdout)
    note = deterministic_note(results)
    if note:
        print(note)
    return 0


def add_parsers(sub: Any) -> None:
    """Add ``train`` and ``evaluate`` to the ``patrol-env`` subcommands."""
    t = sub.add_parser(
        "train",
        help="train MaskablePPO on the single-agent decision view",
        description="Train MaskablePPO on the single-agent decision view; the "
        "model and its env config go to --out.",
    )
    t.add_argument(
        "--map", default="office", help="map name (e.g. office, cumberland) or .graph path"
    )
    t.add_argument("--robots", type=int, default=8, help="team size")
    t.add_argument("--timesteps", type=int, default=100_000, help="total decisions")
    t.add_argument("--noise", type=float, default=0.0, help="sensor flip probability")
    t.add_argument("--seed", type=int, default=0, help="training seed")
    t.add_argument("--out", required=True, help="training directory (model.zip, logs, ...)")
    t.add_argument(
        "--n-envs",
        type=int,
        default=1,
        help="episodes stepped side by side (the vec env of --vec-env)",
    )
    t.add_argument(
        "--vec-env",
        choices=("patrol", "dummy", "subproc"),
        default="patrol",
        help="vectorised env kind: patrol (agents.vec_env.PatrolVecEnv, one "
        "process; graph observations use dummy), dummy (SB3 DummyVecEnv) or "
        "subproc (one process per env, <= cores)",
    )
    t.add_argument("--duration", type=float, help="episode length (s) (default: 3600)")
    t.add_argument(
        "--reward",
        choices=("idleness", "visit", "none"),
        help="PatrolConfig.reward (default: idleness)",
    )
    t.add_argument(
        "--reward-f-weight", type=float, help="PatrolConfig.reward_f_weight (default: 0)"
    )
    t.add_argument(
        "--reward-consensus-bonus",
        type=float,
        help="PatrolConfig.reward_consensus_bonus (default: 0)",
    )
    t.add_argument(
        "--idleness-scale", type=float, help="PatrolConfig.idleness_scale (default: 100)"
    )
    t.add_argument(
        "--action-mode",
        choices=("neighbors", "any"),
        help="PatrolConfig.action_mode (default: neighbors)",
    )
    t.add_argument(
        "--reward-interval-weight",
        type=float,
        default=0.0,
        help="average-idleness term: minus this weight times T/s^2 times the average "
        "idleness, paid per visit as the change of the vertex's mean interval (the env's "
        "reward_interval_weight, passed by agents.PatrolDecisionEnv)",
    )
    t.add_argument(
        "--reward-sq-weight",
        type=float,
        help="experimental (agents.ExperimentalReward sq_weight): minus this weight "
        "times the squared-idleness integral",
    )
    t.add_argument(
        "--reward-visit-bonus",
        type=float,
        help="experimental (agents.ExperimentalReward visit_bonus): + this many s^2 "
        "of idleness integral per visit",
    )
    t.add_argument(
        "--reward-interval-form",
        choices=("exact", "continuous", "linear"),
        help="experimental (agents.ExperimentalReward interval_form): how the "
        "interval term is paid: exact (default: per visit, the change of the "
        "vertex's mean interval), continuous (per second, the mean interval "
        "each vertex would have if visited now) or linear (per revisit of v, "
        "v's reference mean interval squared, from earlier episodes)",
    )
    t.add_argument(
        "--interval-target",
        type=float,
        metavar="SECONDS",
        help="experimental (agents.ExperimentalReward interval_target): hold the "
        "training episodes' average idleness at or below this by dual ascent "
        "on --reward-interval-weight (its starting value)",
    )
    t.add_argument(
        "--interval-step",
        type=float,
        help="experimental: dual step (default 1): the weight changes by this times "
        "the relative excess of each finished episode's average idleness over "
        "--interval-target",
    )
    t.add_argument(
        "--fidelity", choices=tuple(FIDELITY_PRESETS), help="PatrolConfig.fidelity (default: graph)"
    )
    t.add_argument(
        "--attribution",
        choices=("robot", "event"),
        default="robot",
        help="which decision a reward is credited to",
    )
    t.add_argument(
        "--time-gamma",
        type=float,
        default=1.0,
        help="discount per simulated second inside a decision's reward",
    )
    t.add_argument("--robot-id", action="store_true", help="append a robot-id one-hot")
    t.add_argument(
        "--no-average-reward",
        action="store_true",
        help="plain rewards (default: differential, minus the running reward rate)",
    )
    t.add_argument(
        "--init-model",
        metavar="ZIP",
        help="continue training this saved model (same observation space; needs "
        "--trust-model) or widen a graph model's weights (safe)",
    )
    t.add_argument(
        "--trust-model",
        action="store_true",
        help="allow --init-model to unpickle the model's optimizer state and schedules "
        "(code runs on load: only for a model you made or trust)",
    )
    t.add_argument("--checkpoint-every", type=int, default=50_000, help="timesteps (0: none)")
    t.add_argument("--max-minutes", type=float, help="stop after this much wall time")
    t.add_argument("--quiet", "--no-progress", action="store_true", help="no progress bar")
    t.add_argument(
        "--metric",
        default="time_avg_idleness",
        choices=RANK_METRICS,
        metavar="METRIC",
        help="episode metric shown while training: any metric with a direction (docs/metrics.md)",
    )
    t.add_argument(
        "--policy",
        choices=("mlp", "graph"),
        default="mlp",
        help="mlp: flat observation, one map; graph: message passing, any maps",
    )
    t.add_argument(
        "--maps",
        metavar="MAP[:N][,MAP[:N]...]",
        help="train across these maps, comma-separated (team size N, default --robots); "
        "--policy graph",
    )
    t.add_argument("--max-vertices", type=int, help="graph padding size (default: largest map)")
    t.add_argument(
        "--obs-visit-stats",
        action="store_true",
        help="graph policy: two more vertex columns, the mean revisit interval so far "
        "and 1/(c+1) (PatrolConfig.obs_visit_stats); an --init-model trained "
        "without them is widened",
    )
    t.add_argument(
        "--obs-knowledge",
        choices=OBS_KNOWLEDGE,
        help="what a robot's observation knows of the team (PatrolConfig.obs_knowledge): "
        "'channels' (default: the honest observation, only what the coordination messages "
        "and sight within comm_range tell it) or 'team' (the oracle: the simulator's idleness, "
        "goals and positions)",
    )
    t.add_argument(
        "--start-vertices",
        metavar="V[,V...]",
        help="'random' (drawn per episode), 'default' or one vertex id per robot, comma-separated",
    )
    t.add_argument(
        "--set",
        action="append",
        metavar="FIELD=VALUE",
        help="any further PatrolConfig field of the training episodes, e.g. failure_rate=0.67 "
        "or message_loss=0.5 (lists as 30,0,12; repeat the flag for more); saved in the env "
        "config, so evaluation replays it",
    )
    t.add_argument(
        "--variant",
        action="append",
        metavar='"FIELD=VALUE ..."',
        help="an episode variant: PatrolConfig fields (space-separated FIELD=VALUE in one "
        "argument); repeat the flag for more; each training episode draws one uniformly "
        "(agents.PatrolDecisionEnv variants), e.g. --variant 'message_loss=0.5 "
        "exchange_loss=0.5' --variant 'message_loss=0 exchange_loss=0'",
    )
    t.set_defaults(func=cmd_train)

    e = sub.add_parser(
        "evaluate",
        help="evaluate a trained model against baselines",
        description="Evaluate a trained model on its training env (flags "
        "override it) and compare it with baselines on the same "
        "seeds.",
    )
    e.add_argument("model", help="training directory or model .zip")
    e.add_argument("--map", help="map (default: the training map)")
    e.add_argument(
        "--seeds", default="3", help="N (seeds 0..N-1), A-B (A..B) or a comma list, as in study"
    )
    e.add_argument("--robots", type=int, help="team size (default: the training one)")
    e.add_argument(
        "--noise", type=float, help="sensor flip probability (default: the training one)"
    )
    e.add_argument("--duration", type=float, help="episode length in s (default: the training one)")
    e.add_argument(
        "--baselines",
        action="append",
        metavar="A[,B...]",
        help="baselines to compare with, comma-separated and/or repeated (default: RAND,CR)",
    )
    e.add_argument(
        "--best",
        action="store_true",
        help="also the best of the ten classic algorithms by --metric",
    )
    e.add_argument(
        "--metric",
        default="time_avg_idleness",
        choices=RANK_METRICS,
        metavar="METRIC",
        help="ranks the table and picks --best: any metric with a direction "
        "(docs/metrics.md), e.g. avg_idleness, worst_idleness, f_score",
    )
    e.add_argument(
        "--start-vertices",
        metavar="V[,V...]",
        help="'default' (the map's rule), 'random' or one vertex id per robot, comma-separated "
        "(default: the model's, or the map's rule on another map or team size)",
    )
    e.add_argument(
        "--fidelity",
        choices=tuple(FIDELITY_PRESETS),
        help="PatrolConfig.fidelity (default: the training one)",
    )
    e.add_argument(
        "--anomalies",
        metavar="V[,V...]",
        help="anomalous vertices, comma-separated, or 'default' (the map's rule) (default: "
        "the model's, or the map's rule on another map)",
    )
    e.add_argument(
        "--set",
        action="append",
        metavar="FIELD=VALUE",
        help="any PatrolConfig field, as in run and study (lists as 30,0,12; pairs as "
        "failures=300:2,1100:4; repeat the flag for more)",
    )
    e.add_argument(
        "--obs-knowledge",
        choices=OBS_KNOWLEDGE,
        help="the model's observation of the team (PatrolConfig.obs_knowledge): 'channels' "
        "(default: the honest observation; 'team' for a model that reads the visit "
        "statistics, which it does not give) or 'team' (the oracle observation, as the "
        "shipped models were trained and evaluated)",
    )
    e.add_argument(
        "--training-faults",
        action="store_true",
        help="also apply the model's training faults (failures, failure_rate, message and "
        "exchange loss, stalls); without it the evaluation is fault-free unless --set gives them",
    )
    e.add_argument("--stochastic", action="store_true", help="sample actions (seeded)")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.add_argument("--json", action="store_true", help="the model's summaries as JSON lines")
    e.set_defaults(func=cmd_evaluate)
