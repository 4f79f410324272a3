"""The compiled twin of :class:`~sb3_tocla.common.learners.ObGDLearner`: its calls in the kernels of
:mod:`sb3_tocla.common.fast_recipe`.

:class:`CompiledObGDLearner` holds numpy views of the policy's parameters, of ObGD's traces and of
the running statistics, and passes them to the kernels as one numba struct per network (a bundle);
:func:`compiled_obgd_unsupported_reason` says which policies it can train.
"""

from __future__ import annotations

import numba
import numpy as np
import torch as th
from numba.core import types
from numba.experimental import structref
from torch import nn

from sb3_tocla.common.fast_recipe import (
    _INVALID_NORMAL,
    _STEPPED,
    _TRACES_NEED_ONE_SAMPLE,
    RECIPE_ACTIVATIONS,
    _actor_step,
    _critic_step,
    _means,
    _score_step,
    _values,
)
from sb3_tocla.common.learners import ObGDLearner
from sb3_tocla.common.obgd import ObGD
from sb3_tocla.common.policies import OnlineActorCriticPolicy

__all__ = ["CompiledObGDLearner", "compiled_obgd_unsupported_reason"]


# What the kernels of fast_recipe read besides their inputs, as one numba struct (a "bundle", one
# per network and batch size): a call then passes (and numba checks and unboxes) one object instead
# of some forty arrays, which would cost more than a small network's arithmetic. The kernels read
# its fields by these names.
_BUNDLE_FIELDS = (
    "norm_mode", "scale", "offset", "obs_mean", "obs_var",
    "ws", "bs", "layer_norm", "eps", "activation", "slope",
    "acts", "pres", "xhats", "stats", "gs", "dh", "l1s",
    "has_head", "head_w", "head_b", "head_z", "head_g", "dh_head", "head_ew", "head_eb",
    "squash", "low", "half_range", "ews", "ebs",
)  # fmt: skip


@structref.register
class _BundleType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(t)) for name, t in fields)


class _Bundle(structref.StructRefProxy):
    """A network's arrays and settings for the kernels (see ``_BUNDLE_FIELDS``)."""


structref.define_proxy(_Bundle, _BundleType, list(_BUNDLE_FIELDS))


@numba.njit(cache=True)
def _new_bundle(
    norm_mode, scale, offset, obs_mean, obs_var, ws, bs, layer_norm, eps, activation, slope,
    acts, pres, xhats, stats, gs, dh, l1s, has_head, head_w, head_b, head_z, head_g, dh_head, head_ew, head_eb,
    squash, low, half_range, ews, ebs,
):  # fmt: skip  # pragma: no cover - compiled
    # _Bundle(...) from Python compiles its constructor again in every process; this one is cached
    return _Bundle(
        norm_mode, scale, offset, obs_mean, obs_var, ws, bs, layer_norm, eps, activation, slope,
        acts, pres, xhats, stats, gs, dh, l1s, has_head, head_w, head_b, head_z, head_g, dh_head, head_ew, head_eb,
        squash, low, half_range, ews, ebs,
    )  # fmt: skip


def _linear_layers(net: nn.Module) -> tuple[list[nn.Linear], bool, list[nn.Module]] | str:
    """The Linear layers of ``Linear [LayerNorm] activation ... Linear``, whether they are normalised, the activations."""
    if not isinstance(net, nn.Sequential) or len(net) == 0:
        return "is not an nn.Sequential"
    layers = list(net)
    layer_norm = len(layers) > 1 and isinstance(layers[1], nn.LayerNorm)
    period = 3 if layer_norm else 2
    if (len(layers) - 1) % period:
        return "is not an MLP of Linear, [LayerNorm,] activation blocks and a Linear output"
    linears = layers[0::period]
    activations = layers[period - 1 :: period]
    norms = layers[1::period] if layer_norm else []
    if not all(type(layer) is nn.Linear for layer in linears):
        return "has layers other than Linear where Linear layers are expected"
    for norm, linear in zip(norms, linears, strict=False):
        if type(norm) is not nn.LayerNorm or norm.elementwise_affine or norm.normalized_shape != (linear.out_features,):
            return "has a layer normalisation other than LayerNorm(width, elementwise_affine=False) after each hidden layer"
    if any(isinstance(a, nn.LayerNorm) for a in activations) or len({type(a) for a in activations}) > 1:
        return "has more than one activation class"
    if any(type(a) not in RECIPE_ACTIVATIONS for a in activations):
        return f"has an activation other than {[a.__name__ for a in RECIPE_ACTIVATIONS]}"
    if any(a.in_features != b.out_features for a, b in zip(linears[1:], linears[:-1], strict=True)):
        return "has layers whose widths do not chain"
    if layer_norm and len({float(n.eps) for n in norms}) > 1:
        return "has layer normalisations with different eps"
    return linears, layer_norm, activations


def compiled_obgd_unsupported_reason(policy: OnlineActorCriticPolicy) -> str | None:
    """
    Why :class:`CompiledObGDLearner` cannot train ``policy``, or None when it can.

    It can for an :class:`~sb3_tocla.common.policies.OnlineActorCriticPolicy` (its own forward
    methods, ``fast_updates=True``) whose actor and critic are MLPs of Linear, optional ``LayerNorm(elementwise_affine=False)``
    and one activation class (ReLU, Tanh, LeakyReLU), an optional standard deviation head, float32
    parameters on the CPU, and ObGD optimisers of one parameter group each over the networks'
    parameters in order; any observation normalisation.

    :param policy: the policy
    :return: the reason, or None
    """
    if not isinstance(policy, OnlineActorCriticPolicy):
        return "the policy is not an OnlineActorCriticPolicy"
    if not policy.fast_updates:
        return "fast_updates is False"
    for method in ("scale_observation", "_box", "actor_mean", "actor_distribution", "value"):
        if getattr(type(policy), method) is not getattr(OnlineActorCriticPolicy, method):
            return f"the policy overrides {method}"
    if policy.observation_normalization not in ("bounds", "none", "running"):
        return f"the observation normalisation {policy.observation_normalization!r} is not implemented"
    obs_dim = int(policy.observation_space.shape[0])
    act_dim = int(policy.action_low.numel())
    for name, out_dim in (("actor", act_dim), ("critic", 1)):
        net = getattr(policy, name)
        found = _linear_layers(net)
        if isinstance(found, str):
            return f"the {name} {found}"
        linears = found[0]
        if linears[0].in_features != obs_dim or linears[-1].out_features != out_dim:
            return f"the {name}'s input or output width is not the observation's or {out_dim}"
        params = list(net.parameters())
        if name == "actor" and policy.actor_std is not None:
            head = policy.actor_std
            if type(head) is not nn.Linear or head.in_features != linears[-1].in_features or head.out_features != act_dim:
                return "the standard deviation head is not a Linear layer on the actor's last hidden layer"
            params += list(head.parameters())
        if any(p.device.type != "cpu" or p.dtype != th.float32 or not p.is_contiguous() for p in params):
            return f"the {name}'s parameters are not contiguous float32 tensors on the CPU"
        optimizer = getattr(policy, f"{name}_optimizer")
        if type(optimizer) is not ObGD or len(optimizer.param_groups) != 1:
            return f"the {name}'s optimiser is not ObGD with one parameter group"
        group = optimizer.param_groups[0]
        if [id(p) for p in group["params"]] != [id(p) for p in params]:
            return f"the {name}'s optimiser's parameters are not the {name}'s, in order"
        if isinstance(group["lr"], th.Tensor) or isinstance(group["kappa"], th.Tensor):
            return f"the {name}'s optimiser's lr or kappa is a tensor"
    return None


class _Network:
    """Numpy views of one MLP's parameters (and of a head's), of its ObGD traces, and work buffers by batch size."""

    def __init__(self, net: nn.Sequential, optimizer: ObGD, head: nn.Linear | None = None) -> None:
        linears, layer_norm, activations = _linear_layers(net)  # type: ignore[misc]
        self.optimizer = optimizer
        self.linears = linears
        self.head = head
        activation = activations[0] if activations else nn.ReLU()
        slope = float(activation.negative_slope) if isinstance(activation, nn.LeakyReLU) else 0.0
        norms = [m for m in net if isinstance(m, nn.LayerNorm)]
        eps = float(norms[0].eps) if norms else 1e-5
        self.widths = [linears[0].in_features] + [layer.out_features for layer in linears]
        self.n_params = 2 * len(linears) + (2 if head is not None else 0)
        self._weights = tuple(layer.weight.detach().numpy() for layer in linears)
        self._biases = tuple(layer.bias.detach().numpy() for layer in linears)
        self.config = (
            self._weights,
            self._biases,
            layer_norm,
            np.float32(eps),
            RECIPE_ACTIVATIONS[type(activation)],
            np.float32(slope),
        )
        empty2, empty1 = np.zeros((0, 0), np.float32), np.zeros(0, np.float32)
        if head is not None:
            self.head_w, self.head_b = head.weight.detach().numpy(), head.bias.detach().numpy()
        else:
            self.head_w, self.head_b = empty2, empty1
        self._buffers: dict[int, tuple] = {}
        self._traces: tuple | None = None
        self._bound_state: dict | None = None

    def buffers(self, n: int) -> tuple:
        """(acts, pres, xhats, stats, gs, dh, l1s, head_z, head_g, dh_head) for a batch of n."""
        buffers = self._buffers.get(n)
        if buffers is None:
            widths = self.widths
            n_layers = len(widths) - 1
            act_dim = self.head_w.shape[0]
            buffers = self._buffers[n] = (
                tuple(np.zeros((n, w), np.float32) for w in widths),
                tuple(np.zeros((n, w), np.float32) for w in widths[1:]),
                tuple(np.zeros((n, w), np.float32) for w in widths[1:]),
                np.zeros((n_layers, n, 2), np.float32),
                tuple(np.zeros((n, w), np.float32) for w in widths[1:]),
                np.zeros((n, max(widths)), np.float32),
                np.zeros(self.n_params, np.float32),
                np.zeros((n, act_dim), np.float32),
                np.zeros((n, act_dim), np.float32),
                np.zeros((n, max(widths)), np.float32),
            )
        return buffers

    def traces(self) -> tuple[tuple, list[tuple[th.Tensor, th.Tensor]]]:
        """
        Views of the traces (weights, biases, head weight, head bias), and the new zero traces of the
        parameters that have none yet: :meth:`commit` puts them in the optimiser's state once a step
        used them (ObGD creates a trace at the first step that needs it).
        """
        state = self.optimizer.state
        if self._traces is not None and state is self._bound_state:
            return self._traces, []
        params = [p for layer in self.linears for p in (layer.weight, layer.bias)]
        if self.head is not None:
            params += [self.head.weight, self.head.bias]
        views, pending = [], []
        for p in params:
            p_state = state.get(p)  # not state[p]: a defaultdict, which would make an entry
            trace = None if p_state is None else p_state.get("trace")
            if trace is None:
                trace = th.zeros_like(p)
                pending.append((p, trace))
            views.append(trace.detach().numpy())
        n = 2 * len(self.linears)
        head = (views[n], views[n + 1]) if self.head is not None else (self.head_w, self.head_b)
        traces = (tuple(views[0:n:2]), tuple(views[1:n:2]), *head)
        if not pending:
            self._traces, self._bound_state = traces, state
        return traces, pending

    def commit(self, pending: list[tuple[th.Tensor, th.Tensor]]) -> None:
        """Put new traces in the optimiser's state (see :meth:`traces`)."""
        for p, trace in pending:
            self.optimizer.state[p]["trace"] = trace

    def no_traces(self) -> tuple:
        """Stand-ins for the traces where none are used (the parameters themselves, never written as traces)."""
        return self._weights, self._biases, self.head_w, self.head_b


class CompiledObGDLearner(ObGDLearner):
    """
    :class:`~sb3_tocla.common.learners.ObGDLearner`'s updates in compiled kernels: one numba call per
    learner call, on the policy's own parameters and ObGD's traces (see :mod:`sb3_tocla.common.fast_recipe`).

    The results are ObGDLearner's to float32 rounding (dot products and norms summed in another order).
    The forward passes of :meth:`means` and :meth:`values` are not reused by the steps (``rows`` is
    ignored, as ObGDLearner ignores it): with running normalisation the statistics change in between.
    Each kernel's arrays and settings are bundled once (per batch size) and kept: make a new learner
    after replacing the policy's parameters (as :func:`~sb3_tocla.common.learner_choice.make_learner` says);
    the optimisers' state (``load_state_dict``) and the running statistics' tensors are followed.

    :param policy: the policy; :func:`compiled_obgd_unsupported_reason` must be None
    :param trace_decay: c = gamma * lambda of the traces, 0 for none
    """

    # the passes are computed row by row, so asking for fewer rows changes no result
    reuses_passes = False

    def __init__(self, policy: OnlineActorCriticPolicy, trace_decay: float = 0.0) -> None:
        reason = compiled_obgd_unsupported_reason(policy)
        if reason is not None:
            raise ValueError(f"CompiledObGDLearner cannot train this policy: {reason}")
        super().__init__(policy, trace_decay)
        self._actor = _Network(policy.actor, policy.actor_optimizer, policy.actor_std)
        self._critic = _Network(policy.critic, policy.critic_optimizer)
        self._has_head = policy.actor_std is not None
        self._obs_dim, self._act_dim = self._actor.widths[0], self._actor.widths[-1]
        self._box = (policy.squash_mean, policy.action_low.numpy(), policy.action_half_range.numpy())
        self._running = policy.observation_normalization == "running"
        # the policy's buffers by name (nn.Module attribute lookups are slow), and the running statistics bound
        self._policy_buffers = policy._buffers
        self._statistics: tuple[th.Tensor | None, th.Tensor | None] = (None, None)
        self._norm: tuple = (0, policy.obs_scale_np, policy.obs_offset_np, np.zeros(0), np.zeros(0))
        #: the kernels' bundles by (network, batch size, with traces)
        self._bundles: dict[tuple, tuple[_Bundle, list]] = {}
        self._bound_states = (policy.actor_optimizer.state, policy.critic_optimizer.state)
        self._check_bindings()

    def _check_bindings(self) -> None:
        """Forget the kept arguments when the running statistics' tensors or the optimisers' states were replaced."""
        if self._running:
            buffers = self._policy_buffers
            mean, var = buffers["obs_mean"], buffers["obs_var"]
            if mean is not self._statistics[0] or var is not self._statistics[1]:
                self._statistics = (mean, var)
                self._norm = (1, self._norm[1], self._norm[2], mean.numpy(), var.numpy())
                self._bundles.clear()
        states = self._bound_states
        if self.policy.actor_optimizer.state is not states[0] or self.policy.critic_optimizer.state is not states[1]:
            self._bound_states = (self.policy.actor_optimizer.state, self.policy.critic_optimizer.state)
            self._bundles.clear()

    # the kernels do not check bounds: the shapes are checked here
    def _obs(self, obs: np.ndarray) -> np.ndarray:
        obs = np.ascontiguousarray(obs)
        if obs.dtype != np.float32 and obs.dtype != np.float64:
            obs = obs.astype(np.float64)
        if obs.ndim != 2 or obs.shape[1] != self._obs_dim:
            raise ValueError(f"observations must have the shape (n, {self._obs_dim}), got {obs.shape}")
        return obs

    def _actions(self, actions: np.ndarray, n: int) -> np.ndarray:
        actions = np.ascontiguousarray(actions, dtype=np.float32)
        if actions.shape != (n, self._act_dim):
            actions = actions.reshape(n, -1)
            if actions.shape[1] != self._act_dim:
                raise ValueError(f"actions must have the shape ({n}, {self._act_dim}), got {actions.shape}")
        return actions

    @staticmethod
    def _per_sample(values: np.ndarray, n: int, name: str) -> np.ndarray:
        values = np.ascontiguousarray(values, dtype=np.float64)
        if values.shape != (n,):
            raise ValueError(f"{name} must have the shape ({n},), got {values.shape}")
        return values

    @staticmethod
    def _hyper(optimizer: ObGD) -> tuple[float, float]:
        group = optimizer.param_groups[0]
        return float(group["lr"]), float(group["kappa"])

    @staticmethod
    def _check(status: int) -> None:
        if status == _TRACES_NEED_ONE_SAMPLE:
            raise ValueError("eligibility traces take one sample per step: train with one env")
        if status == _INVALID_NORMAL:
            raise ValueError(
                "the actor's mean or standard deviation is not valid for torch.distributions.Normal (NaN mean or "
                "action, or a standard deviation that is not > 0)"
            )

    def _build(self, network: _Network, n: int, traced: bool) -> tuple[_Bundle, list]:
        """A network's bundle for a batch of n, and the traces to commit after a step (kept when there are none)."""
        acts, pres, xhats, stats, gs, dh, l1s, head_z, head_g, dh_head = network.buffers(n)
        pending: list = []
        if traced:
            (ews, ebs, head_ew, head_eb), pending = network.traces()
        else:
            ews, ebs, head_ew, head_eb = network.no_traces()
        bundle = _new_bundle(
            *self._norm, *network.config, acts, pres, xhats, stats, gs, dh, l1s,
            network.head is not None, network.head_w, network.head_b, head_z, head_g, dh_head, head_ew, head_eb,
            *self._box, ews, ebs,
        )  # fmt: skip
        if not pending:
            self._bundles[id(network), n, traced] = (bundle, pending)
        return bundle, pending

    def _bundle(self, network: _Network, n: int, traced: bool = False) -> tuple[_Bundle, list]:
        self._check_bindings()
        kept = self._bundles.get((id(network), n, traced))
        return kept if kept is not None else self._build(network, n, traced)

    def _commit(self, network: _Network, pending: list, status: int) -> None:
        if pending and status == _STEPPED:
            network.commit(pending)
            self._bundles.clear()

    def means(self, obs: np.ndarray) -> tuple[np.ndarray, bool]:
        obs = self._obs(obs)
        means, stds, finite = _means(obs, self._bundle(self._actor, len(obs))[0])
        if self._has_head:
            self.stds = stds
        return means, finite

    def values(self, obs: np.ndarray) -> tuple[np.ndarray, bool]:
        obs = self._obs(obs)
        return _values(obs, self._bundle(self._critic, len(obs))[0])

    def critic_step(self, obs: np.ndarray, targets: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        obs = self._obs(obs)
        decay = self.trace_decay
        bundle, pending = self._bundle(self._critic, len(obs), decay > 0.0 and len(obs) == 1)
        lr, kappa = self._hyper(self.policy.critic_optimizer)
        targets = self._per_sample(targets, len(obs), "targets")
        values, status = _critic_step(obs, targets, float(decay), lr, kappa, bundle)
        self._check(status)
        self._commit(self._critic, pending, status)
        return values

    def actor_step(
        self, obs: np.ndarray, actions: np.ndarray, weights: np.ndarray, denominator: int, rows: np.ndarray | None = None
    ) -> float:
        obs = self._obs(obs)
        n = len(obs)
        actions, weights = self._actions(actions, n), self._per_sample(weights, n, "weights")
        lr, kappa = self._hyper(self.policy.actor_optimizer)
        bundle = self._bundle(self._actor, n)[0]
        return _actor_step(obs, actions, weights, float(denominator), lr, kappa, bundle)[0]

    def score_step(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        advantages: np.ndarray,
        stds: np.ndarray,
        entropy_coef: float,
        denominator: int,
        rows: np.ndarray | None = None,
    ) -> float:
        obs = self._obs(obs)
        n = len(obs)
        actions, advantages = self._actions(actions, n), self._per_sample(advantages, n, "advantages")
        # a learned sigma: the scheduled one is not read (the advantages stand in for it)
        stds = advantages if self._has_head else self._per_sample(stds, n, "stds")
        decay = self.trace_decay
        bundle, pending = self._bundle(self._actor, n, decay > 0.0 and n == 1 and denominator == 1)
        lr, kappa = self._hyper(self.policy.actor_optimizer)
        loss, status = _score_step(
            obs, actions, advantages, stds, float(entropy_coef), float(denominator), float(decay), lr, kappa, bundle
        )
        self._check(status)
        self._commit(self._actor, pending, status)
        return loss
