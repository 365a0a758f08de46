"""The graph policy's sparse message passing computes what the dense formula of its module
docstring computes (``a_mean @ h`` and ``l_mean @ h`` with (V, V) matrices per graph), on one
map, on several maps of different sizes padded together, and for every saved graph model on
a fixed batch of observations (the same actions)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("sb3_contrib")

import patrol_env  # noqa: E402
from agents.graph_policy import OWN_VERTEX, GraphExtractor, neighbour_means  # noqa: E402
from agents.policy import read_meta  # noqa: E402
from patrol_env.config import PatrolConfig  # noqa: E402

MODELS = Path(__file__).resolve().parents[1] / "examples/models"
CUMBERLAND = str(
    Path(__file__).resolve().parents[2] / "shared/maps/patrolling_sim/cumberland.graph"
)


def dense_forward(ext: GraphExtractor, obs: dict) -> torch.Tensor:
    """The extractor's output by the dense formula: batched (V, V) matrix products."""
    x, lengths = obs["nodes"], obs["edges"]
    valid = obs["node_mask"].unsqueeze(-1).to(x.dtype)
    t = obs["time"].unsqueeze(1).expand(-1, x.shape[1], 1)
    adj = (lengths > 0).to(x.dtype)
    deg = adj.sum(-1, keepdim=True).clamp(min=1.0)
    a_mean, l_mean = adj / deg, lengths / deg
    h = torch.relu(ext.inp(torch.cat([x, t], dim=-1))) * valid
    for layer in ext.layers:
        out = layer.self_(h) + layer.nb(a_mean @ h) + layer.len(l_mean @ h)
        h = h + torch.relu(out) * valid
    g = h.sum(1) / valid.sum(1).clamp(min=1.0)
    own = (h * x[..., OWN_VERTEX : OWN_VERTEX + 1]).sum(1)
    ctx = torch.cat([own, g], dim=-1)
    z = torch.relu(ext.score_v(h) + ext.score_c(ctx).unsqueeze(1))
    logits = ext.score_out(z).squeeze(-1)
    return torch.cat([logits, ext.value(ctx)], dim=-1)


def collect(envs, steps: int, seed: int = 0):
    """Every robot's graph observation and mask over ``steps`` random steps of each env."""
    rows, masks = [], []
    rng = np.random.default_rng(seed)
    for k, env in enumerate(envs):
        obs, _ = env.reset(seed=seed + k)
        for _ in range(steps):
            for a in env.possible_agents:
                rows.append({key: np.array(v) for key, v in obs[a]["observation"].items()})
                masks.append(np.array(obs[a]["action_mask"], dtype=bool))
            acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
            obs, *_ = env.step(acts)
            if not env.agents:
                break
    batch = {key: torch.from_numpy(np.stack([r[key] for r in rows])).float() for key in rows[0]}
    return batch, torch.from_numpy(np.stack(masks))


def _extractor(V: int, F: int, seed: int) -> GraphExtractor:
    from gymnasium import spaces

    torch.manual_seed(seed)
    space = spaces.Dict(
        {
            "nodes": spaces.Box(-np.inf, np.inf, (V, F), np.float32),
            "edges": spaces.Box(0, np.inf, (V, V), np.float32),
            "node_mask": spaces.Box(0, 1, (V,), np.float32),
            "robot": spaces.Box(0, np.inf, (2,), np.float32),
            "time": spaces.Box(0, 1, (1,), np.float32),
        }
    )
    ext = GraphExtractor(space, hidden=16, rounds=3)
    with torch.no_grad():  # biases away from 0, so every term matters
        for p in ext.parameters():
            p.add_(0.1 * torch.randn_like(p))
    return ext


def _check_same(ext: GraphExtractor, obs: dict) -> None:
    obs_a = {k: v.clone().requires_grad_(k == "nodes") for k, v in obs.items()}
    obs_b = {k: v.clone().requires_grad_(k == "nodes") for k, v in obs.items()}
    sparse, dense = ext(obs_a), dense_forward(ext, obs_b)
    torch.testing.assert_close(sparse, dense, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(ext.logits(obs), dense[..., : ext.V], rtol=1e-5, atol=1e-5)
    w = torch.randn_like(dense)
    ga = torch.autograd.grad((sparse * w).sum(), [*ext.parameters(), obs_a["nodes"]])
    gb = torch.autograd.grad((dense * w).sum(), [*ext.parameters(), obs_b["nodes"]])
    for a, b in zip(ga, gb):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
    # scoring only the allowed goals: the same logits there, the fill value elsewhere
    gen = torch.Generator().manual_seed(0)
    mask = torch.rand(dense.shape[0], ext.V, generator=gen) < 0.1
    mask[0] = False  # a row with no allowed goal
    masked = ext.logits(obs_a, mask, fill=-1e9)
    expect = torch.where(mask, dense_forward(ext, obs_b)[..., : ext.V], torch.tensor(-1e9))
    torch.testing.assert_close(masked, expect, rtol=1e-5, atol=1e-5)
    w = torch.randn_like(masked) * mask
    wrt = [*ext.parameters(), obs_a["nodes"]]
    ga = torch.autograd.grad((masked * w).sum(), wrt, allow_unused=True)  # no value head
    gb = torch.autograd.grad((expect * w).sum(), [*ext.parameters(), obs_b["nodes"]])
    for x, a, b in zip(wrt, ga, gb):
        torch.testing.assert_close(torch.zeros_like(x) if a is None else a, b, rtol=1e-4, atol=1e-5)


def test_one_map_batch_equals_the_dense_formula():
    """Every observation with the same edges (the shared (2V, V) operator), a batch of one
    and a batch with a vertex-feature column of the visit statistics."""
    env = patrol_env.make(CUMBERLAND, n_robots=8, obs_mode="graph", duration=600.0)
    obs, _ = collect([env], 12)
    ext = _extractor(obs["nodes"].shape[1], obs["nodes"].shape[2], seed=1)
    _check_same(ext, obs)
    _check_same(ext, {k: v[:1] for k, v in obs.items()})
    env2 = patrol_env.make("office", n_robots=3, obs_mode="graph", obs_visit_stats=True)
    obs2, _ = collect([env2], 30)
    _check_same(_extractor(obs2["nodes"].shape[1], obs2["nodes"].shape[2], seed=2), obs2)


def test_maps_of_several_sizes_padded_together_equal_the_dense_formula():
    """Graphs with different edges in one batch (the per-graph operator), padding vertices
    (node_mask 0, no edges) included."""
    envs = [
        patrol_env.make(m, n_robots=3, obs_mode="graph", max_vertices=44, duration=300.0)
        for m in ("office", "corridor", "grid")
    ]
    obs, _ = collect(envs, 10)
    assert len({tuple(e.flatten().tolist()) for e in obs["edges"][:: 3 * 10]}) > 1
    assert (obs["node_mask"] == 0).any()
    _check_same(_extractor(44, obs["nodes"].shape[2], seed=3), obs)


def test_neighbour_means_by_hand():
    """A path 0 - 1 - 2 (lengths 2 and 4) and an isolated vertex 3: vertex 1's means are
    (h0 + h2) / 2 and (2 h0 + 4 h2) / 2; vertex 3's are 0."""
    L = torch.zeros(1, 4, 4)
    L[0, 0, 1] = L[0, 1, 0] = 2.0
    L[0, 1, 2] = L[0, 2, 1] = 4.0
    h = torch.arange(8.0).reshape(4, 1, 2)  # (V, B, H)
    a, ln = neighbour_means(L)(h)
    torch.testing.assert_close(a[1, 0], (h[0, 0] + h[2, 0]) / 2)
    torch.testing.assert_close(ln[1, 0], (2 * h[0, 0] + 4 * h[2, 0]) / 2)
    torch.testing.assert_close(a[0, 0], h[1, 0])
    torch.testing.assert_close(ln[2, 0], 4 * h[1, 0])
    assert not a[3].any() and not ln[3].any()
    # the same two graphs and a different one in a batch: each its own means
    L2 = torch.cat([L, L, torch.zeros(1, 4, 4)])
    h2 = torch.arange(24.0).reshape(4, 3, 2)
    a2, _ = neighbour_means(L2)(h2)
    torch.testing.assert_close(a2[1, 1], (h2[0, 1] + h2[2, 1]) / 2)
    assert not a2[:, 2].any()


def _random_graphs(gen, n: int, V: int, m: int) -> torch.Tensor:
    """``n`` random undirected graphs on the first ``m`` of ``V`` vertices (the others are
    padding), positive edge lengths, (n, V, V)."""
    out = torch.zeros(n, V, V)
    for k in range(n):
        w = torch.rand(m, m, generator=gen) * 5.0 + 0.5
        keep = torch.rand(m, m, generator=gen) < 0.3
        upper = torch.triu(w * keep, diagonal=1)
        out[k, :m, :m] = upper + upper.t()
    return out


def _random_obs(gen, edges: torch.Tensor, m: int, F: int) -> dict:
    """Random node features on the valid vertices, a one-hot own vertex, random times."""
    n, V, _ = edges.shape
    nodes = torch.zeros(n, V, F)
    nodes[:, :m] = torch.rand(n, m, F, generator=gen)
    nodes[..., OWN_VERTEX] = 0.0
    own = torch.randint(0, m, (n,), generator=gen)
    nodes[torch.arange(n), own, OWN_VERTEX] = 1.0
    node_mask = torch.zeros(n, V)
    node_mask[:, :m] = 1.0
    return {
        "nodes": nodes,
        "edges": edges,
        "node_mask": node_mask,
        "time": torch.rand(n, 1, generator=gen),
    }


def test_random_inputs_in_any_call_order_equal_the_dense_formula():
    """Random graphs and features, one graph shared by the batch (the operator kept between
    calls) or several graphs (the per-graph operator), with and without padding, in an order
    that switches between them: every call gives the dense formula's outputs and gradients,
    and changing the caller's edge tensor after a call changes nothing kept."""
    gen = torch.Generator().manual_seed(5)
    V, F = 12, 6
    ext = _extractor(V, F, seed=4)
    one, other = _random_graphs(gen, 2, V, V)
    padded = _random_graphs(gen, 1, V, 9)[0]
    batches = [
        (one.expand(20, V, V).clone(), V),
        (other.expand(7, V, V).clone(), V),
        (one.expand(1, V, V).clone(), V),
        (_random_graphs(gen, 6, V, V), V),  # six graphs
        (one.expand(33, V, V).clone(), V),
        (other.expand(9, V, V), V),  # an expanded view (stride 0), as the MAPPO buffer keeps
        (one.expand(9, V, V), V),
        (padded.expand(5, V, V).clone(), 9),
        (torch.cat([one.expand(3, V, V), padded.expand(3, V, V)]), 9),
    ]
    for edges, m in batches:
        _check_same(ext, _random_obs(gen, edges, m, F))
    obs = _random_obs(gen, one.expand(4, V, V).clone(), V, F)
    before = ext(obs).detach()
    obs["edges"].mul_(2.0)  # the caller reuses its buffer for another graph
    torch.testing.assert_close(ext(obs), dense_forward(ext, obs), rtol=1e-5, atol=1e-5)
    obs["edges"].div_(2.0)
    torch.testing.assert_close(ext(obs).detach(), before, rtol=0, atol=0)


def _graph_models():
    out = []
    for d in sorted(MODELS.iterdir()):
        meta = d / "env_config.json"
        if meta.is_file() and json.loads(meta.read_text()).get("policy") == "graph":
            out.append(d)
    return out


@pytest.mark.parametrize("model_dir", _graph_models(), ids=lambda d: d.name)
def test_saved_graph_models_load_and_act_as_with_the_dense_formula(model_dir):
    """Each committed graph model: the same logits as the dense formula on a fixed batch of
    observations of its own env, hence the same greedy actions, through MaskablePPO too."""
    from sb3_contrib import MaskablePPO

    model = MaskablePPO.load(str(model_dir / "model.zip"), device="cpu")
    cfg = PatrolConfig.from_dict(read_meta(model_dir)["patrol_config"])
    env = patrol_env.make(cfg.map, config=cfg.replace(duration=min(cfg.duration, 600.0)))
    obs, masks = collect([env], 15, seed=7)
    ext = model.policy.features_extractor
    with torch.no_grad():
        sparse, dense = ext(obs), dense_forward(ext, obs)
    torch.testing.assert_close(sparse, dense, rtol=1e-5, atol=1e-5)
    V = ext.V
    neg = torch.tensor(-1e9)
    greedy = torch.where(masks, dense[:, :V], neg).argmax(-1)
    assert torch.equal(torch.where(masks, sparse[:, :V], neg).argmax(-1), greedy)
    acts, _ = model.predict(
        {k: v.numpy() for k, v in obs.items()},
        action_masks=masks.numpy(),
        deterministic=True,
    )
    assert np.array_equal(acts, greedy.numpy())
