"""A message-passing patrol policy over the graph observation, in plain torch (no
torch_geometric), for sb3-contrib ``MaskablePPO``.

The graph observation (:mod:`patrol_env.graph_obs`) gives per-vertex features ``nodes``
(V, F), edge lengths ``edges`` (V, V; 0 = no edge), ``node_mask`` and ``time``.  The network:

1. ``h_v = relu(W_in [x_v, t])`` for every vertex (t broadcast);
2. ``rounds`` residual message-passing layers over the edges:
   ``h_v += relu(W_self h_v + W_nb mean_{u~v} h_u + W_len mean_{u~v} len_uv h_u)``
   (dense (V, V) batched matmuls; padding vertices have no edges and are masked out);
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

    def forward(
        self, h: torch.Tensor, a_mean: torch.Tensor, l_mean: torch.Tensor, valid: torch.Tensor
    ) -> torch.Tensor:
        out = self.self_(h) + self.nb(a_mean @ h) + self.len(l_mean @ h)
        return h + torch.relu(out) * valid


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

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        x, lengths = obs["nodes"], obs["edges"]
        valid = obs["node_mask"].unsqueeze(-1)  # (B, V, 1)
        t = obs["time"].unsqueeze(1).expand(-1, x.shape[1], 1)
        adj = (lengths > 0).to(x.dtype)
        deg = adj.sum(-1, keepdim=True).clamp(min=1.0)
        a_mean, l_mean = adj / deg, lengths / deg
        h = torch.relu(self.inp(torch.cat([x, t], dim=-1))) * valid
        for layer in self.layers:
            h = layer(h, a_mean, l_mean, valid)
        g = h.sum(1) / valid.sum(1).clamp(min=1.0)  # (B, H)
        own = (h * x[..., OWN_VERTEX : OWN_VERTEX + 1]).sum(1)  # (B, H)
        ctx = torch.cat([own, g], dim=-1)
        z = torch.relu(self.score_v(h) + self.score_c(ctx).unsqueeze(1))
        logits = self.score_out(z).squeeze(-1)
        return torch.cat([logits, self.value(ctx)], dim=-1)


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
