"""Benchmark: multi-agent collection and training speed, and the parallel env's step cost.

    python benchmarks/bench_batch.py [--code PATH ...] [--repeats 3] [--seconds 3]
                                     [--envs 1,4,16,64] [--mappo-seconds 60] [--only NAME ...]

Measured on cumberland (8 robots, ``../shared/maps/patrolling_sim``), a random masked policy
(a uniformly random valid goal for every robot; the env reads only the deciding robots'):

``batch``       frames/s of :func:`patrol_env.make_batch` alone (numpy policy), B episodes
``torchrl``     frames/s of a TorchRL ``Collector`` over :class:`PatrolTorchRLEnv` (B episodes)
``pettingzoo``  frames/s of a TorchRL ``Collector`` over ``PettingZooWrapper`` of the parallel
                env (default infos; B > 1 through TorchRL's in-process ``SerialEnv``)
``mappo``       frames/s of ``examples/mappo_torchrl.py`` (collection + updates; its own
                frames/s at the last batch), the default backend of each checkout, with
                the flat actor (``mappo``) and the graph actor (``mappo graph``, ``--obs
                graph``)
``step``        median wall time of one 3600 s ``env.step`` episode (random masked actions,
                default infos, every agent's ``decision`` read)
``scaling``     RAND (``patrol_env.rollout``) wall time per robot-second of simulated time on
                broughton, 600 s episodes, 8 and 128 robots, and their ratio

A frame is one env step of one episode (a batched step of B episodes is B frames).  Every
measurement runs in a subprocess importing one checkout (``--code``, default this one; e.g.
``--code /work/main .`` for before/after); checkouts alternate measurement by measurement
and repeat by repeat, so machine load hits them alike; medians are printed.  A checkout
without the batched or the TorchRL env reports "-" for those rows.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve()
SHARED = HERE.parents[1].parent / "shared/maps/patrolling_sim"
CUMBERLAND = str(SHARED / "cumberland.graph")
BROUGHTON = str(SHARED / "broughton.graph")
ROBOTS = 8


# ---- measurements (run inside a worker subprocess) --------------------------------------------
def _masked_random_td():
    """A TorchRL policy module: a uniformly random valid action per robot."""
    import torch
    from tensordict.nn import TensorDictModule

    class Pick(torch.nn.Module):
        def forward(self, mask):
            return (torch.rand(mask.shape) * mask).argmax(-1)

    return TensorDictModule(
        Pick(), in_keys=[("robot", "action_mask")], out_keys=[("robot", "action")]
    )


def _collect(env, frames_per_batch: int, seconds: float) -> float:
    """frames/s of a Collector after one warm-up batch, for at least ``seconds``."""
    import torch
    from torchrl.collectors import Collector

    torch.set_num_threads(1)
    col = Collector(
        env,
        _masked_random_td(),
        frames_per_batch=frames_per_batch,
        total_frames=-1,
        auto_register_policy_transforms=False,
    )
    it = iter(col)
    next(it)
    t0 = time.perf_counter()
    frames = 0
    while time.perf_counter() - t0 < seconds:
        frames += next(it).numel()
    dt = time.perf_counter() - t0
    col.shutdown()
    return frames / dt


def m_batch(B: int, seconds: float):
    import numpy as np

    import patrol_env

    if not hasattr(patrol_env, "make_batch"):
        return None
    benv = patrol_env.make_batch(CUMBERLAND, B, n_robots=ROBOTS)
    obs, _ = benv.reset(seed=0)
    rng = np.random.default_rng(0)

    def run(limit):
        nonlocal obs
        t0, frames = time.perf_counter(), 0
        while time.perf_counter() - t0 < limit:
            m = obs["action_mask"]
            obs, *_ = benv.step((rng.random(m.shape) * m).argmax(-1))
            frames += B
        return frames / (time.perf_counter() - t0)

    run(min(1.0, seconds))  # warm-up: the simulators' path caches
    return run(seconds)


def m_torchrl(B: int, seconds: float):
    try:
        from patrol_env.integrations.torchrl import PatrolTorchRLEnv
    except ImportError:
        return None
    env = PatrolTorchRLEnv(CUMBERLAND, B, n_robots=ROBOTS)
    env.set_seed(0)
    return _collect(env, B * max(8, 1024 // B), seconds)


def m_pettingzoo(B: int, seconds: float):
    from torchrl.envs import SerialEnv
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    import patrol_env

    def make():
        return PettingZooWrapper(
            patrol_env.make(CUMBERLAND, n_robots=ROBOTS),
            use_mask=True,
            categorical_actions=True,
            return_state=True,
        )

    env = make() if B == 1 else SerialEnv(B, make)
    env.set_seed(0)
    return _collect(env, B * 4 if B > 4 else 16, seconds)


def m_step(episodes: int):
    import numpy as np

    import patrol_env

    env = patrol_env.make(CUMBERLAND, n_robots=ROBOTS, duration=3600.0)

    def episode(seed):
        rng = np.random.default_rng(seed)
        t0 = time.perf_counter()
        obs, infos = env.reset(seed=seed)
        while env.agents:
            acts = {}
            for a in env.agents:
                info = infos[a]
                if info["decision"]:
                    valid = np.flatnonzero(obs[a]["action_mask"])
                    acts[a] = int(valid[int(rng.random() * len(valid))])
                else:
                    acts[a] = info["goal"]
            obs, _, _, _, infos = env.step(acts)
        return time.perf_counter() - t0

    episode(10_000)
    return statistics.median(episode(s) for s in range(episodes))


def m_scaling(n: int, repeats: int):
    import baselines
    import patrol_env

    env = patrol_env.make(BROUGHTON, n_robots=n, duration=600.0)
    pol = baselines.make("RAND")
    patrol_env.rollout(env, pol, seed=10_000)
    ts = [patrol_env.rollout(env, pol, seed=s)["wall_time"] for s in range(repeats)]
    return statistics.median(ts) / (n * 600.0)


def m_mappo(code: str, seconds: float, obs: str = "flat"):
    """frames/s of the checkout's example (its own log), cumberland, 8 robots, the flat or
    the graph actor."""
    import tempfile

    ex = Path(code) / "examples/mappo_torchrl.py"
    with tempfile.TemporaryDirectory() as out:
        cmd = [
            sys.executable,
            str(ex),
            "--map",
            CUMBERLAND,
            "--robots",
            str(ROBOTS),
            "--minutes",
            str(seconds / 60.0),
            "--frames",
            "2048",
            "--minibatch",
            "512",
            "--eval-seeds",
            "0-0",  # one greedy episode after training (not in the frames/s)
            "--obs",
            obs,
            "--duration",
            "1200",
            "--out",
            out,
        ]
        env = dict(os.environ, PYTHONPATH=code)
        subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
        rows = [json.loads(x) for x in (Path(out) / "log.jsonl").read_text().splitlines()]
    return rows[-1]["frames"] / rows[-1]["seconds"]


def worker(name: str, args: dict) -> None:
    code = args.pop("code")
    if name == "mappo":
        print(json.dumps(m_mappo(code, **args)))
        return
    fn = {
        "batch": m_batch,
        "torchrl": m_torchrl,
        "pettingzoo": m_pettingzoo,
        "step": m_step,
        "scaling": m_scaling,
    }[name]
    print(json.dumps(fn(**args)))


# ---- orchestration ----------------------------------------------------------------------------
def run_worker(code: str, name: str, **kwargs):
    env = dict(os.environ, PYTHONPATH=code)
    payload = json.dumps({"code": code, **kwargs})
    r = subprocess.run(
        [sys.executable, str(HERE), "--worker", name, payload],
        env=env,
        capture_output=True,
        text=True,
        cwd=code,
    )
    if r.returncode != 0:
        raise RuntimeError(f"{name} {kwargs} on {code} failed:\n{r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--code", nargs="+", default=[str(HERE.parents[1])])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=3.0, help="per frames/s measurement")
    ap.add_argument("--envs", default="1,4,16,64")
    ap.add_argument("--episodes", type=int, default=5, help="env.step episodes per repeat")
    ap.add_argument("--mappo-seconds", type=float, default=60.0)
    ap.add_argument(
        "--only",
        nargs="*",
        default=None,
        help="subset of batch torchrl pettingzoo mappo step scaling, or a row's label "
        "(e.g. 'mappo graph', 'torchrl B=16')",
    )
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("payload", nargs="?", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        worker(a.worker, json.loads(a.payload))
        return
    codes = [str(Path(c).resolve()) for c in a.code]
    Bs = [int(x) for x in a.envs.split(",")]
    jobs = []
    for B in Bs:
        for name in ("batch", "torchrl", "pettingzoo"):
            jobs.append((f"{name} B={B}", name, {"B": B, "seconds": a.seconds}))
    jobs.append(("mappo", "mappo", {"seconds": a.mappo_seconds}))
    jobs.append(("mappo graph", "mappo", {"seconds": a.mappo_seconds, "obs": "graph"}))
    jobs.append(("step", "step", {"episodes": a.episodes}))
    for n in (8, 128):
        jobs.append((f"scaling n={n}", "scaling", {"n": n, "repeats": 2}))
    if a.only:
        jobs = [j for j in jobs if j[1] in a.only or j[0] in a.only]
    results: dict[tuple[str, str], list] = {}
    for r in range(a.repeats):
        for label, name, kw in jobs:
            order = codes if r % 2 == 0 else codes[::-1]
            for code in order:
                v = run_worker(code, name, **kw)
                results.setdefault((label, code), []).append(v)
                print(
                    f"  repeat {r} {label:<18} {Path(code).name:<10} {v}",
                    file=sys.stderr,
                    flush=True,
                )
    med = {k: (statistics.median(v) if None not in v else None) for k, v in results.items()}
    print(
        f"bench_batch {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
        f"median of {a.repeats}, cumberland {ROBOTS} robots unless noted"
    )
    head = "| measurement | " + " | ".join(Path(c).name for c in codes) + " |"
    print(head)
    print("|" + "---|" * (len(codes) + 1))
    for label, name, _ in jobs:
        cells = []
        for c in codes:
            v = med[(label, c)]
            if v is None:
                cells.append("-")
            elif name == "step":
                cells.append(f"{v * 1000:.0f} ms")
            elif name == "scaling":
                cells.append(f"{v * 1e6:.2f} us")
            else:
                cells.append(f"{v:,.0f} frames/s")
        print(f"| {label} | " + " | ".join(cells) + " |")
    if all((f"scaling n={n}", codes[0]) in med for n in (8, 128)):
        for c in codes:
            r8, r128 = med[("scaling n=8", c)], med[("scaling n=128", c)]
            print(f"scaling ratio 128/8 robots, {Path(c).name}: {r128 / r8:.2f}x")


if __name__ == "__main__":
    main()
