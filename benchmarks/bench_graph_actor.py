"""The graph actor's own cost, two checkouts in one process: forward + backward of a PPO
minibatch, and the collection's forward of one batched step's deciding robots.

    python benchmarks/bench_graph_actor.py --code OLD NEW [--minibatch 512] [--step 16]
        [--repeats 15] [--threads 1]

Each checkout's ``agents/graph_policy.py`` is loaded under its own name, both extractors get
the same weights (hidden 32, 3 rounds), and they alternate call by call on the same entries:
graph observations of cumberland with 8 robots (random masked goals, the current checkout's
env), scored on the allowed goals only as ``agents.mappo`` does.  The clock is
``time.process_time`` (CPU time of this process), so other jobs on the machine slow both
alike instead of deciding the comparison.  Prints the median per call and the ratio, and
checks that both give the same logits and gradients (max relative difference).
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time
from pathlib import Path

import numpy as np

CUMBERLAND = str(
    Path(__file__).resolve().parents[2] / "shared/maps/patrolling_sim/cumberland.graph"
)


def load_module(code: str, name: str):
    spec = importlib.util.spec_from_file_location(name, Path(code) / "agents/graph_policy.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def observations(n: int, seed: int = 0):
    """``n`` robot observations (dict of float tensors) and masks from random episodes."""
    import torch

    import patrol_env

    env = patrol_env.make(CUMBERLAND, n_robots=8, obs_mode="graph", duration=1200.0)
    rng = np.random.default_rng(seed)
    rows, masks = [], []
    obs, _ = env.reset(seed=seed)
    while len(rows) < n:
        for a in env.agents:
            rows.append({k: np.array(v) for k, v in obs[a]["observation"].items()})
            masks.append(np.array(obs[a]["action_mask"], dtype=bool))
        acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
        obs, *_ = env.step(acts)
        if not env.agents:
            obs, _ = env.reset(seed=seed + len(rows))
    batch = {k: torch.from_numpy(np.stack([r[k] for r in rows[:n]])).float() for k in rows[0]}
    return batch, torch.from_numpy(np.stack(masks[:n]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--code", nargs=2, required=True, metavar=("OLD", "NEW"))
    ap.add_argument("--minibatch", type=int, default=512)
    ap.add_argument("--step", type=int, default=16, help="entries of a collection forward")
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    import torch
    from gymnasium import spaces

    torch.set_num_threads(a.threads)
    obs, mask = observations(a.minibatch)
    space = spaces.Dict(
        {k: spaces.Box(-np.inf, np.inf, v.shape[1:], np.float32) for k, v in obs.items()}
    )
    mods = [load_module(c, f"graph_policy_{k}") for k, c in enumerate(a.code)]
    torch.manual_seed(0)
    exts = [m.GraphExtractor(space) for m in mods]
    exts[1].load_state_dict(exts[0].state_dict())
    gen = torch.Generator().manual_seed(1)
    act = torch.multinomial(mask.float(), 1, generator=gen)[:, 0]
    small = {k: v[: a.step] for k, v in obs.items()}

    def fb(ext):
        logits = ext.logits(obs, mask, fill=-1e9)
        logp = torch.log_softmax(logits, -1)
        loss = -logp.gather(-1, act[:, None]).mean() + 0.01 * (logp.exp() * logp).sum(-1).mean()
        ext.zero_grad()
        loss.backward()
        return logits, [p.grad.clone() for p in ext.parameters() if p.grad is not None]

    def forward(ext):
        with torch.no_grad():
            return ext.logits(small, mask[: a.step], fill=-1e9)

    (l0, g0), (l1, g1) = fb(exts[0]), fb(exts[1])
    diff = max(
        float((l0 - l1).detach().abs().max()),
        *(float((x - y).abs().max() / (x.abs().max() + 1e-12)) for x, y in zip(g0, g1)),
    )
    print(f"max difference of logits / relative of gradients: {diff:.2e}")
    for name, fn, reps in (
        (f"forward + backward, minibatch {a.minibatch}", fb, a.repeats),
        (f"forward, {a.step} entries", forward, 20 * a.repeats),
    ):
        times: list[list[float]] = [[], []]
        for r in range(reps):
            for k in (0, 1) if r % 2 == 0 else (1, 0):
                t0 = time.process_time()
                fn(exts[k])
                times[k].append(time.process_time() - t0)
        old, new = (statistics.median(t) * 1e3 for t in times)
        print(f"{name}: {old:.3f} ms -> {new:.3f} ms CPU (new / old {new / old:.2f})")


if __name__ == "__main__":
    main()
