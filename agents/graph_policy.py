"""A message-passing patrol policy over the graph observation, in plain torch (no
torch_geometric), for sb3-contrib ``MaskablePPO``.

The graph observation (:mod:`patrol_env.graph_obs`) gives per-vertex features ``nodes``
(V, F), edge lengths ``edges`` (V, V; 0 = no edge), ``node_mask`` and ``time``.  The network:

1. ``h_v = relu(W_in [x_v, t])`` for every vertex (t broadcast);
2. ``rounds`` residual message-passing layers over the edges:
   ``h_v += relu(W_self h_v + W_nb mean_{u~v} h_u + W_len mean_{u~v} len_uv h_u)``
   (sparse products with the normalised adjacency, built once per map, :func:`neighbour_means`;
   padding vertices have no edges and are masked out);
3. a readout: ``g`` = mean of ``h`` over the valid vertices, ``h_own`` = ``h`` at the robot's
   vertex (feature ``own_vertex``);
4. the logit of goal v is ``w . relu(W_v h_v + W_c [h_own, g])`` (an MLP on ``[h_v, h_own,
   g]`` with its first layer split, so the context is projected once, not once per vertex): one
   shared scorer per vertex, so the same weights serve every map size and numbering (invalid
   goals are masked by MaskablePPO); the value is ``Linear(MLP([g, h_own]))``.

No parameter depends on the number of vertices V: padding vertices carry no edges, are left
out of every mean and get masked logits, so the same weights give the same logits on the m map
vertices and the same value at any padding V >= m (up to float rounding).  SB3 still builds a
policy for one ``Discrete(V)`` action space; :func:`agents.policy.fit_graph_policy` rebuilds
a saved policy for another V with the same weights.

:class:`GraphExtractor` is the SB3 features extractor (it outputs ``[V logits, value
features]``); :class:`GraphPolicy` is ``MaskableActorCriticPolicy`` with an empty MLP between
them and heads that read those two parts directly (``MaskablePPO(GraphPolicy, env)``).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from gymnasium import spaces
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from patrol_env.graph_obs import NODE_FEATURES

OWN_VERTEX = NODE_FEATURES.index("own_vertex")


class MessagePassing(nn.Module):
    """One residual round: self, neighbour-mean and length-weighted neighbour-mean terms."""

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.self_ = nn.Linear(hidden, hidden)
        self.nb = nn.Linear(hidden, hidden, bias=False)
        self.len = nn.Linear(hidden, hidden, bias=False)

    def forward(self, h: torch.Tensor, means: Callable, valid: torch.Tensor | None) -> torch.Tensor:
        """``h`` (V, B, H) vertex-major; ``means(h)`` gives the neighbour mean and the
        length-weighted neighbour mean, each (V, B, H) (:func:`neighbour_means`); ``valid``
        (V, B, 1), or None when every vertex is valid."""
        V, B, H = h.shape
        a_h, l_h = means(h)
        out = torch.addmm(self.self_.bias, h.reshape(V * B, H), self.self_.weight.t())
        # accumulated in place: addmm's backward keeps its two factors, not its sum
        out.addmm_(a_h.reshape(V * B, H), self.nb.weight.t())
        out.addmm_(l_h.reshape(V * B, H), self.len.weight.t())
        out = torch.relu_(out).reshape(V, B, H)
        return h + (out if valid is None else out * valid)


class _ConstantSparse(torch.autograd.Function):
    """``(A @ x, L @ x)`` for two constant sparse (n, n) matrices, with their transposes
    ``AT``, ``LT`` built once beside them: the backward is ``AT @ ga + LT @ gl``, with no
    transposing, coalescing or stacking per call."""

    @staticmethod
    def forward(ctx, x, A, L, AT, LT):
        ctx.transposes = (AT, LT)
        return torch.sparse.mm(A, x), torch.sparse.mm(L, x)

    @staticmethod
    def backward(ctx, ga, gl):
        AT, LT = ctx.transposes  # (an unused output's gradient comes as zeros)
        gx = torch.sparse.mm(AT, ga)
        gx.addmm_(LT, gl)
        return gx, None, None, None, None


def _normalised_adjacency(
    row: torch.Tensor, col: torch.Tensor, ln: torch.Tensor, n: int
) -> tuple[torch.Tensor, ...]:
    """The sparse (n, n) matrices ``A / deg`` and ``L / deg`` of the edges (row, col) (sorted
    by row, then col) with lengths ``ln``, every row divided by its number of edges (at least
    1), and their transposes: ``(A, L, AT, LT)``."""
    inv = 1.0 / torch.bincount(row, minlength=n).clamp(min=1).to(ln.dtype)[row]
    index = torch.stack([row, col])

    def sparse(values: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        M = torch.sparse_coo_tensor(
            index,
            values,
            (n, n),
            is_coalesced=True,  # sorted by row, then column, no duplicates
            check_invariants=False,
        )
        return M, M.t().coalesce()

    A, AT = sparse(inv)
    L, LT = sparse(ln * inv)
    return A, L, AT, LT


class _NeighbourMeans:
    """``h`` (V, B, H) -> ``(A @ h, L @ h)`` for the sparse operators ``ops`` of
    :func:`_normalised_adjacency` over ``rows`` rows (h viewed as (rows, -1))."""

    def __init__(self, ops: tuple[torch.Tensor, ...], rows: int) -> None:
        self.ops, self.rows = ops, rows

    def __call__(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        a, ln = _ConstantSparse.apply(h.reshape(self.rows, -1), *self.ops)
        return a.view_as(h), ln.view_as(h)


def neighbour_means(lengths: torch.Tensor) -> Callable:
    """The neighbour means of a batch of graphs as a sparse operator on vertex-major
    features: for ``lengths`` (B, V, V) (0 = no edge), a function of ``h`` (V, B, H) returning
    ``(mean_{u~v} h_u, mean_{u~v} len_uv h_u)`` per vertex v (0 for a vertex without edges).

    The normalised adjacency ``A / deg`` and the lengths ``L / deg`` are sparse matrices:
    (V, V) applied to h viewed as (V, B*H) when every graph of the batch has the same edges
    (one map: the usual case, :func:`shared_neighbour_means`), else (VB, VB) over the
    (vertex, graph) pairs applied to h viewed as (VB, H).
    """
    B, V, _ = lengths.shape
    if (
        B >= 1
        and (
            B == 1
            or lengths.stride(0) == 0  # one graph expanded
            or torch.equal(lengths, lengths[:1].expand_as(lengths))
        )
    ):
        return shared_neighbour_means(lengths[0])
    # vertex-major order (u, b, w): the flat row u*B + b and column w*B + b come sorted
    u, b, w = (lengths.transpose(0, 1) > 0).nonzero(as_tuple=True)
    ops = _normalised_adjacency(u * B + b, w * B + b, lengths[b, u, w], V * B)
    return _NeighbourMeans(ops, V * B)


def shared_neighbour_means(graph: torch.Tensor) -> Callable:
    """:func:`neighbour_means` of a batch whose graphs all have the edge lengths ``graph``
    (V, V): the (V, V) operators, applied to h (V, B, H) viewed as (V, B*H) for any B."""
    u, w = (graph > 0).nonzero(as_tuple=True)  # sorted by u, then w
    return _NeighbourMeans(_normalised_adjacency(u, w, graph[u, w], graph.shape[0]), graph.shape[0])


class GraphExtractor(BaseFeaturesExtractor):
    """Per-vertex goal logits and value features from the graph observation (module doc)."""

    def __init__(self, observation_space: spaces.Dict, hidden: int = 32, rounds: int = 3) -> None:
        V, F = observation_space["nodes"].shape
        super().__init__(observation_space, features_dim=V + hidden)
        self.V, self.hidden = V, hidden
        self.inp = nn.Linear(F + 1, hidden)
        self.layers = nn.ModuleList(MessagePassing(hidden) for _ in range(rounds))
        self.score_v = nn.Linear(hidden, hidden)
        self.score_c = nn.Linear(2 * hidden, hidden, bias=False)
        self.score_out = nn.Linear(hidden, 1)
        self.value = nn.Sequential(nn.Linear(2 * hidden, hidden), nn.ReLU())
        self._shared = None  # (edge lengths (V, V), their shared_neighbour_means), see _means

    def _means(self, lengths: torch.Tensor) -> Callable:
        """:func:`neighbour_means` of ``lengths`` (B, V, V), the operator of the last batch
        whose graphs were all one graph kept and reused while the batches show that graph
        (one map: built once per map, not once per call)."""
        kept = self._shared
        if (
            kept is not None
            and kept[0].dtype == lengths.dtype
            and kept[0].shape == lengths.shape[1:]
            and len(lengths)
            and (
                torch.equal(lengths[0], kept[0])  # an expanded graph: its one (V, V)
                if lengths.stride(0) == 0
                else torch.equal(lengths, kept[0].expand_as(lengths))
            )
        ):
            return kept[1]
        means = neighbour_means(lengths)
        if means.rows == lengths.shape[1]:  # the batch's graphs are one graph
            self._shared = (lengths[0].detach().clone(), means)
        return means

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        h, ctx = self._trunk(obs)
        return torch.cat([self._scores(h, ctx), self.value(ctx)], dim=-1)

    def logits(self, obs: dict[str, torch.Tensor], mask: torch.Tensor | None = None, fill=-1e9):
        """The V goal logits (``forward(obs)[..., :V]``, without the value features); with a
        bool ``mask`` (B, V) only the allowed goals are scored, the others get ``fill``."""
        h, ctx = self._trunk(obs)
        if mask is None:
            return self._scores(h, ctx)
        b, v = mask.nonzero(as_tuple=True)
        z = torch.relu(self.score_v(h[v, b]) + self.score_c(ctx)[b])
        out = torch.full(mask.shape, fill, dtype=h.dtype)
        return out.index_put((b, v), self.score_out(z).squeeze(-1))

    def _scores(self, h: torch.Tensor, ctx: torch.Tensor) -> torch.Tensor:
        """Every vertex's goal logit (B, V) from ``h`` (V, B, H) and the context."""
        z = torch.relu(self.score_v(h) + self.score_c(ctx).unsqueeze(0))
        return self.score_out(z).squeeze(-1).t()

    def _trunk(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """(h (V, B, H) after the message passing, context ``[h_own, g]`` (B, 2H)); computed
        vertex-major so that the message passing is two sparse products per round
        (:func:`neighbour_means`)."""
        x = obs["nodes"].transpose(0, 1)  # (V, B, F)
        V, B, F = x.shape
        node_mask = obs["node_mask"]
        valid_b = node_mask.transpose(0, 1).unsqueeze(-1).to(x.dtype)  # (V, B, 1)
        valid = None if bool((node_mask != 0).all()) else valid_b
        w, bias = self.inp.weight, self.inp.bias
        if B == 0:  # no entries: empty outputs, still connected to the weights for autograd
            zero = w.sum() * 0.0
            return x.new_zeros(V, 0, w.shape[0]) + zero, x.new_zeros(0, 2 * w.shape[0]) + zero
        means = self._means(obs["edges"])
        h = torch.addmm(bias, x.reshape(V * B, F), w[:, :F].t()).reshape(V, B, w.shape[0])
        h = torch.relu_(h.add_(obs["time"].reshape(1, B, 1) * w[:, F]))  # time, broadcast
        if valid is not None:
            h = h * valid
        for layer in self.layers:
            h = layer(h, means, valid)
        g = h.sum(0) / valid_b.sum(0).clamp(min=1.0)  # (B, H)
        own = (h * x[..., OWN_VERTEX : OWN_VERTEX + 1]).sum(0)  # (B, H)
        return h, torch.cat([own, g], dim=-1)


class _Slice(nn.Module):
    def __init__(self, start: int, stop: int | None) -> None:
        super().__init__()
        self.start, self.stop = start, stop

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x[..., self.start : self.stop]


class GraphPolicy(MaskableActorCriticPolicy):
    """MaskableActorCriticPolicy whose action logits are the extractor's per-vertex scores and
    whose value reads its value features (``features_extractor_kwargs``: ``hidden``,
    ``rounds``)."""

    def __init__(self, observation_space, action_space, lr_schedule, **kwargs) -> None:
        kwargs["features_extractor_class"] = GraphExtractor
        kwargs["net_arch"] = {"pi": [], "vf": []}
        kwargs["share_features_extractor"] = True
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        hidden = self.features_extractor.hidden
        # the logits are everything before the last ``hidden`` features: no parameter or
        # slice depends on the number of vertices V (agents.policy.fit_graph_policy)
        self.action_net = _Slice(0, -hidden)
        self.value_net = nn.Sequential(_Slice(-hidden, None), nn.Linear(hidden, 1))
        self.optimizer = self.optimizer_class(
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )


def widen_input(old_state: dict[str, torch.Tensor], policy: nn.Module, n_old: int) -> list[str]:
    """Load a trained graph policy's parameters ``old_state`` into ``policy``, whose
    observation has more per-vertex feature columns: the first ``n_old`` columns of every input
    layer ``...inp.weight`` keep their trained weights, the time column (the last) too, and the
    new columns start at 0, so the widened network computes exactly what the old one did until
    training moves them.  Every other parameter must match in shape.  Returns the widened keys.
    """
    new_state = policy.state_dict()
    widened = []
    for key, old in old_state.items():
        if key not in new_state:
            raise ValueError(f"widen_input: {key!r} of the trained model is not in the policy")
        new = new_state[key]
        if old.shape == new.shape:
            new_state[key] = old
        elif (
            key.endswith("inp.weight")
            and old.shape[0] == new.shape[0]
            and old.shape[1] == n_old + 1
            and new.shape[1] > old.shape[1]
        ):
            w = torch.zeros_like(new)
            w[:, :n_old] = old[:, :n_old]
            w[:, -1] = old[:, -1]  # the time column comes after the features
            new_state[key] = w
            widened.append(key)
        else:
            raise ValueError(
                f"widen_input: {key!r} has shape {tuple(old.shape)} in the trained "
                f"model and {tuple(new.shape)} in the policy (only the input "
                f"layer may gain feature columns)"
            )
    policy.load_state_dict(new_state)
    return widened
