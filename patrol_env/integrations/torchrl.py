"""A native TorchRL env over the batched env (:mod:`patrol_env.batch`): TensorDicts in and out.

    from patrol_env.integrations.torchrl import PatrolTorchRLEnv
    env = PatrolTorchRLEnv("cumberland", num_envs=16, n_robots=8)
    env.set_seed(0)
    td = env.rollout(100)          # batch size [16, 100]

Needs the optional ``marl`` extra (``pip install 'patrol_env[marl]'``: torch, torchrl,
tensordict).  Batch size ``[B]``; the robots form the group ``"robot"`` (TorchRL's multi-agent
convention, :class:`torchrl.envs.utils.MarlGroupMapType.ALL_IN_ONE_GROUP`), N robots padded as
in the batched env:

==================================  ==================  ======================================
key                                 shape               content
==================================  ==================  ======================================
``("robot", "observation")``        (B, N, 5V+1)        float32; graph mode: a nested entry of
                                                        the graph arrays (``nodes``, ``edges``,
                                                        ``node_mask``, ``robot``, ``time``)
``("robot", "action_mask")``        (B, N, V) bool      the valid goals (padding: action 0)
``("robot", "deciding")``           (B, N, 1) bool      the robots whose action is read
``("robot", "robot_mask")``         (B, N, 1) bool      the robots that exist (not padding)
``"state"``                         (B, S) float32      the centralised state
``"time"``, ``"elapsed"``           (B, 1) float32      simulated time and the step's seconds
``("robot", "action")``             (B, N) int64        input: the goal vertex (Categorical V,
                                                        its mask updated every step, shared
                                                        with the spec's clones, so that
                                                        ``rollout`` without a policy,
                                                        ``rand_step``, ``RandomPolicy`` and a
                                                        policy-less collector sample valid
                                                        goals: :class:`LiveMaskCategorical`)
``("robot", "reward")``             (B, N, 1) float32   the parallel env's rewards
``"done"``, ``"terminated"``,       (B, 1) bool         the episode ended (truncation at
``"truncated"``                                         ``duration``; never terminated)
``("robot", "done")`` etc.          (B, N, 1) bool      the same per robot (for losses keyed
                                                        by the group)
``("episode", name)``               (B, 1) float32      with ``episode_metrics=(name, ...)``:
                                                        the team metric at the last step of
                                                        an episode ending now, -1.0 elsewhere
                                                        (and where undefined)
==================================  ==================  ======================================

TorchRL drives the resets (the batched env runs with ``autoreset_mode="disabled"``): a done
episode is reset by ``env.reset`` with a ``"_reset"`` mask, as collectors do.  Each step's
outputs are fresh tensors (a collector keeps every step's tensordict until it stacks the
batch), ``torch.from_numpy`` views of the batched env's per-step copies (no second copy).
``step_and_maybe_reset`` (what a collector calls every frame) is the env's own: the step,
TorchRL's ``step_mdp`` and ``maybe_reset`` in one pass, with the same output (new containers
over the step's tensors, as ``step_mdp`` makes them).
The env has no device by default (``device=None``; its tensors are CPU tensors): a
``Collector`` built without ``device=`` then keeps its carrier as it is, where over an env
with a device it casts the carrier to that device every step (``Collector.rollout``,
torchrl/collectors/_single.py; about 8 % of a B = 16 collection, docs/results/perf-2026-12-25.md).
``set_seed(s)``
sets the base seed of the next full reset; episode seeds derive from it as documented in
:mod:`patrol_env.batch`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

try:
    import torch
    from tensordict import TensorDict, TensorDictBase, is_tensor_collection
    from torchrl.data import Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase
except ImportError as exc:  # the optional "marl" extra
    raise ImportError(
        "patrol_env.integrations.torchrl needs torch, torchrl and tensordict: "
        "pip install 'patrol_env[marl]'"
    ) from exc

from patrol_env.batch import PatrolBatchEnv
from patrol_env.env import UNDEFINED
from patrol_env.validate import InputError, metric_names
from patrol_env.validate import seed as validate_seed

GROUP = "robot"
#: the entries TorchRL's ``step_mdp`` leaves out of the next root (the reward, done and reset
#: keys of the root and of the robot group; the root's ``"next"``)
_DONE_KEYS = ("done", "terminated", "truncated", "_reset")
_ROOT_DROP = frozenset((*_DONE_KEYS, "next"))
_GROUP_DROP = frozenset((*_DONE_KEYS, "reward"))


def _bool_spec(shape) -> Categorical:
    return Categorical(2, shape=torch.Size(shape), dtype=torch.bool)


class LiveMaskCategorical(Categorical):
    """The action spec: a masked ``Categorical`` whose mask the env updates in place every
    step, shared by its clones.  TorchRL's ``RandomPolicy`` and a policy-less collector
    sample from a clone of the env's action spec taken when they are built
    (``torchrl/envs/utils.py``, ``RandomPolicy.__init__``; ``torchrl/collectors/_single.py``),
    so with a plain ``Categorical`` they would keep the mask of that moment."""

    def update_mask(self, mask) -> None:
        cur = getattr(self, "mask", None)  # unset while Categorical.__init__ runs
        if mask is None or cur is None or cur.shape != torch.Size(mask.shape):
            super().update_mask(mask)
            if self.mask is not None:
                self.mask = self.mask.clone()  # our own tensor, written in place from now on
        else:
            cur.copy_(mask)

    def clone(self) -> LiveMaskCategorical:
        twin = LiveMaskCategorical(
            n=self.space.n, shape=self.shape, device=self.device, dtype=self.dtype
        )
        twin.mask = self.mask  # the same tensor: the clone sees every later update
        return twin


class PatrolTorchRLEnv(EnvBase):
    """TorchRL env of ``num_envs`` patrol episodes (see the module docstring).

    Args:
        map: the map, as for :func:`patrol_env.make_batch`.
        num_envs: episodes stepped together (the batch size B).
        maps: map entries drawn per episode, as for :func:`patrol_env.make_batch`.
        episode_metrics: live team metric names (the metrics registry, docs/metrics.md)
            reported as ``("episode", name)`` when an episode ends (e.g.
            ``("time_avg_idleness",)``; one name, a sequence or None; an unknown name is an
            ``InputError`` with the close names).
        device: torch device of the outputs; None (default): no device, CPU tensors.
        max_robots: pad the robot axis to this many robots.
        **options: :class:`~patrol_env.config.PatrolConfig` fields, as for
            :func:`patrol_env.make`.
    """

    batch_locked = True

    def __init__(
        self,
        map: Any = "office",
        num_envs: int = 1,
        *,
        maps: Any = None,
        episode_metrics: tuple[str, ...] = (),
        device: Any = None,
        max_robots: int | None = None,
        **options: Any,
    ) -> None:
        for name in ("autoreset_mode", "copy"):
            if name in options:
                raise InputError(
                    f"PatrolTorchRLEnv: {name} is not an option here: TorchRL drives the "
                    f"resets (the batched env runs with autoreset_mode='disabled', copy=True)"
                )
        episode_metrics = metric_names(episode_metrics, "PatrolTorchRLEnv: episode_metrics")
        self.batch = PatrolBatchEnv(
            map,
            num_envs,
            maps=maps,
            autoreset_mode="disabled",
            copy=True,
            max_robots=max_robots,
            **options,
        )
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.episode_metrics = episode_metrics
        self._seed: int | None = None
        self._cpu = torch.device("cpu")
        #: the device of the tensordicts built here (None: a device-less env, CPU tensors)
        self._td_device = None if self.device is None else self._cpu
        self._group_size = torch.Size([num_envs, self.batch.N])
        self._make_specs()
        self._action_leaf = self.action_spec[GROUP, "action"]

    # ---- specs ----------------------------------------------------------------------------
    def _make_specs(self) -> None:
        b = self.batch
        B, N, V = b.num_envs, b.N, b.V
        space = b.single_observation_space
        if b.graph_mode:
            obs = Composite(
                {
                    key: Unbounded(
                        shape=(B, N, *s.shape[1:]),
                        dtype=torch.int8 if s.dtype == np.int8 else torch.float32,
                    )
                    for key, s in space["observation"].spaces.items()
                },
                shape=(B, N),
            )
        else:
            obs = Unbounded(shape=(B, N, space["observation"].shape[-1]), dtype=torch.float32)
        self.observation_spec = Composite(
            {
                GROUP: Composite(
                    {
                        "observation": obs,
                        "action_mask": _bool_spec((B, N, V)),
                        "deciding": _bool_spec((B, N, 1)),
                        "robot_mask": _bool_spec((B, N, 1)),
                    },
                    shape=(B, N),
                ),
                "state": Unbounded(shape=(B, b.state_size), dtype=torch.float32),
                "time": Unbounded(shape=(B, 1), dtype=torch.float32),
                "elapsed": Unbounded(shape=(B, 1), dtype=torch.float32),
                **(
                    {
                        "episode": Composite(
                            {
                                k: Unbounded(shape=(B, 1), dtype=torch.float32)
                                for k in self.episode_metrics
                            },
                            shape=(B,),
                        )
                    }
                    if self.episode_metrics
                    else {}
                ),
            },
            shape=(B,),
        )
        self.action_spec = Composite(
            {
                GROUP: Composite(
                    {
                        "action": LiveMaskCategorical(
                            V,
                            shape=(B, N),
                            dtype=torch.int64,
                            mask=torch.ones((B, N, V), dtype=torch.bool),
                        )
                    },
                    shape=(B, N),
                )
            },
            shape=(B,),
        )
        self.reward_spec = Composite(
            {
                GROUP: Composite(
                    {"reward": Unbounded(shape=(B, N, 1), dtype=torch.float32)}, shape=(B, N)
                )
            },
            shape=(B,),
        )
        self.done_spec = Composite(
            {
                "done": _bool_spec((B, 1)),
                "terminated": _bool_spec((B, 1)),
                "truncated": _bool_spec((B, 1)),
                GROUP: Composite(
                    {
                        "done": _bool_spec((B, N, 1)),
                        "terminated": _bool_spec((B, N, 1)),
                        "truncated": _bool_spec((B, N, 1)),
                    },
                    shape=(B, N),
                ),
            },
            shape=(B,),
        )

    # ---- conversion -----------------------------------------------------------------------
    # TensorDict._new_unsafe: the tensors come with the shapes of the specs (built above), so
    # the per-step validation of the public constructor is skipped.  Every output is a fresh
    # tensor (a collector keeps a step's tensordict until it stacks the batch), most of them
    # torch.from_numpy views of the batched env's copies.
    def _obs_td(self, obs: dict, info, rew=None, done=None) -> TensorDict:
        b = self.batch
        B, N = b.num_envs, b.N
        dev = self._td_device
        mask = torch.from_numpy(obs["action_mask"].view(np.bool_))
        self._action_leaf.update_mask(mask)
        o = obs["observation"]
        if b.graph_mode:
            ob = TensorDict._new_unsafe(
                {k: torch.from_numpy(v) for k, v in o.items()}, batch_size=(B, N), device=dev
            )
        else:
            ob = torch.from_numpy(o)
        # done, truncated, terminated (never) and their per-robot copies: disjoint views of
        # one array
        flags = np.zeros((3, B, N + 1), dtype=bool)
        if done is not None:
            flags[:2] = done[:, None]
        f = torch.from_numpy(flags)
        group = {
            "observation": ob,
            "action_mask": mask,
            "deciding": torch.from_numpy(obs["deciding"]).unsqueeze(-1),
            "robot_mask": torch.from_numpy(obs["robot_mask"]).unsqueeze(-1),
            "done": f[0, :, 1:, None],
            "terminated": f[2, :, 1:, None],
            "truncated": f[1, :, 1:, None],
        }
        if rew is not None:
            group["reward"] = torch.from_numpy(rew.astype(np.float32)).unsqueeze(-1)
        clock = np.empty((B, 2), dtype=np.float32)
        clock[:, 0] = info["time"]
        clock[:, 1] = info["elapsed"]
        c = torch.from_numpy(clock)
        out = {
            GROUP: TensorDict._new_unsafe(group, batch_size=(B, N), device=dev),
            "state": torch.from_numpy(obs["state"]),
            "time": c[:, 0:1],
            "elapsed": c[:, 1:2],
            "done": f[0, :, :1],
            "terminated": f[2, :, :1],
            "truncated": f[1, :, :1],
        }
        if self.episode_metrics:
            names = self.episode_metrics
            metrics = np.full((B, len(names)), UNDEFINED, dtype=np.float32)
            if done is not None and done.any():
                final = info.get("final_info", {})
                for j, k in enumerate(names):
                    if k in final:
                        metrics[:, j] = final[k]
            m = torch.from_numpy(metrics)
            out["episode"] = TensorDict._new_unsafe(
                {k: m[:, j : j + 1] for j, k in enumerate(names)}, batch_size=(B,), device=dev
            )
        td = TensorDict._new_unsafe(out, batch_size=self.batch_size, device=dev)
        return td if self.device in (None, self._cpu) else td.to(self.device)

    def _step_proc_data(self, next_tensordict_out: TensorDictBase) -> TensorDictBase:
        """TorchRL's per-step completion of a step's output (reshape rewards and done flags
        to their specs' shapes, add missing done keys), with type checks when
        ``run_type_checks`` is set.  :meth:`_obs_td` writes every reward and done key at its
        spec's shape already, so without type checks there is nothing to do."""
        if self.run_type_checks:
            return super()._step_proc_data(next_tensordict_out)
        return next_tensordict_out

    # ---- EnvBase --------------------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        b = self.batch
        mask = None
        if tensordict is not None:
            r = tensordict.get("_reset", None)
            if r is not None:
                mask = r.reshape(b.num_envs, -1).any(-1)
            rg = tensordict.get((GROUP, "_reset"), None)
            if rg is not None:
                g = rg.reshape(b.num_envs, -1).any(-1)
                mask = g if mask is None else mask | g
        if mask is not None and not b._started:
            mask = None
        # the action spec whose mask each step writes, looked up once per reset
        self._action_leaf = self.action_spec[GROUP, "action"]
        if mask is None or bool(mask.all()):
            obs, info = b.reset(seed=self._seed)
            self._seed = None
        else:
            obs, info = b.reset(options={"reset_mask": mask.cpu().numpy()})
        return self._obs_td(obs, info)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        acts = tensordict.get((GROUP, "action")).cpu().numpy()
        obs, rew, term, trunc, info = self.batch.step(acts)
        return self._obs_td(obs, info, rew, trunc | term)

    def _step_and_maybe_reset(
        self, tensordict: TensorDictBase
    ) -> tuple[TensorDictBase, TensorDictBase]:
        """TorchRL's step, ``step_mdp`` and ``maybe_reset`` in one pass (what collectors call
        every frame): the step's output goes under ``"next"`` of ``tensordict`` as in
        ``EnvBase.step``, and the next root is ``step_mdp``'s (new containers at every level,
        the same leaf tensors: the root's entries but the done, reset and reward keys, then
        the step's observation and done entries), built without TorchRL's key-tree walks;
        the episodes that ended are reset as ``maybe_reset`` does.  Inputs this shortcut
        does not cover (type checks, post-step hooks, partial steps, a preset ``"next"``,
        another device or batch size) take TorchRL's own path."""
        if (
            self.run_type_checks
            or self._post_step_mdp_hooks is not None
            or self.device not in (None, self._cpu)
            or tensordict.device not in (None, self._cpu)
            or tensordict.batch_size != self.batch_size
            or "_step" in tensordict.keys()
            or "next" in tensordict.keys()
        ):
            return super()._step_and_maybe_reset(tensordict)
        acts = tensordict.get((GROUP, "action")).cpu().numpy()
        obs, rew, term, trunc, info = self.batch.step(acts)
        done = trunc | term
        nxt = self._obs_td(obs, info, rew, done)
        tensordict.set("next", nxt)
        root = self._next_root(tensordict, nxt)
        if done.any():
            root = self.maybe_reset(root)
        return tensordict, root

    def _next_root(self, td: TensorDictBase, nxt: TensorDictBase) -> TensorDictBase:
        """``step_mdp(td)`` of TorchRL's env base (``_StepMDP(env, exclude_action=False)``)
        for this env's keys: every entry of ``nxt`` is an observation, a done flag or the
        reward."""
        out, group = {}, {}
        for k, v in td.items():
            if k == GROUP:
                for kg, vg in v.items():
                    if kg not in _GROUP_DROP:
                        group[kg] = vg.copy() if is_tensor_collection(vg) else vg
            elif k not in _ROOT_DROP:
                out[k] = v.copy() if is_tensor_collection(v) else v
        for k, v in nxt.items():
            if k == GROUP:
                for kg, vg in v.items():
                    if kg != "reward":
                        group[kg] = vg.copy() if is_tensor_collection(vg) else vg
            else:
                out[k] = v.copy() if is_tensor_collection(v) else v
        dev = self._td_device
        out[GROUP] = TensorDict._new_unsafe(group, batch_size=self._group_size, device=dev)
        return TensorDict._new_unsafe(out, batch_size=self.batch_size, device=dev)

    def _set_seed(self, seed: int | None) -> None:
        self._seed = None if seed is None else validate_seed(seed, "set_seed(seed)")
