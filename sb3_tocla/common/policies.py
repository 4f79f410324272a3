"""The actor-critic policy shared by AC, CACLA, FAC and TOCLA: two separate MLPs, two optimisers."""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.common.utils import ConstantSchedule
from torch import nn

from sb3_tocla.common.normalization import CLIP, EPSILON, RunningMoments

__all__ = [
    "DEFAULT_ADAM_EPS",
    "MAX_SCALED_BOUND",
    "OBSERVATION_NORMALIZATIONS",
    "OnlineActorCriticPolicy",
    "network_widths",
    "observation_scaling",
    "sparse_init_",
]

#: what ``normalize_observations`` takes: True or "bounds" (each bounded dimension to [-1, 1]),
#: "running" (running mean and variance, VecNormalize's arithmetic), False or "none"
OBSERVATION_NORMALIZATIONS = (True, False, "bounds", "running", "none")

# Adam's epsilon for both networks. With batch-1 online updates most gradient entries are tiny, and
# with eps = 1e-8 Adam turns each of them into a full-size step; 0.01 (the value the paper's authors
# used) reproduces the paper's learning curves. See docs/policies.md for the measurement.
DEFAULT_ADAM_EPS = 0.01


#: bounds beyond this (in absolute value) are taken as no bound: a dimension is scaled only when
#: both its bounds are finite, distinct and within it. Larger finite bounds are usually stand-ins
#: for "unbounded" (float32's largest value, 3.4e38, in CartPole's velocities), and scaling by them
#: would shrink every observation to about zero.
MAX_SCALED_BOUND = 1e6


def observation_scaling(low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    The affine map x -> x * scale + offset that takes each bounded observation dimension to [-1, 1].

    :param low: the observation space's lower bounds
    :param high: its upper bounds
    :return: ``scale`` and ``offset`` (1 and 0 on the dimensions left as they are), and which
        dimensions are scaled: those whose bounds are finite, distinct and at most
        :data:`MAX_SCALED_BOUND` in absolute value
    """
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        scaled = (np.abs(low) <= MAX_SCALED_BOUND) & (np.abs(high) <= MAX_SCALED_BOUND) & (high > low)
    scale = np.where(scaled, 2.0 / np.where(scaled, high - low, 1.0), 1.0)
    offset = np.where(scaled, -low * scale - 1.0, 0.0)
    return scale, offset, scaled


#: the hidden layers of both networks when ``net_arch`` is None
DEFAULT_NET_ARCH = (400, 300)


def _is_width_list(widths: object) -> bool:
    return isinstance(widths, (list, tuple)) and all(
        isinstance(w, (int, np.integer)) and not isinstance(w, (bool, np.bool_)) and w >= 1 for w in widths
    )


def network_widths(net_arch: list[int] | dict[str, list[int]] | list[dict[str, list[int]]] | None) -> dict[str, list[int]]:
    """
    The hidden layer widths of the actor (``pi``) and the critic (``vf``), from ``net_arch`` in SB3's forms.

    As in SB3's actor-critic policies: one list is the hidden layers of both networks; a dict gives each
    its own, and a network the dict leaves out has no hidden layer (``dict(pi=[8])``: a linear critic);
    the old form ``[dict(pi=[...], vf=[...])]`` is read as its dict, with SB3's deprecation warning.

    :param net_arch: None (400-300 for both), a list of widths, ``dict(pi=[...], vf=[...])`` (either
        key may be left out), or a one-element list holding such a dict
    :return: ``dict(pi=[...], vf=[...])`` of plain ints
    """
    if net_arch is None:
        return dict(pi=list(DEFAULT_NET_ARCH), vf=list(DEFAULT_NET_ARCH))
    arch: object = net_arch
    if isinstance(arch, list) and len(arch) == 1 and isinstance(arch[0], dict):
        warnings.warn(
            "As shared layers in the mlp_extractor are removed since SB3 v1.8.0, you should now pass directly a "
            "dictionary and not a list (net_arch=dict(pi=..., vf=...) instead of net_arch=[dict(pi=..., vf=...)])",
            stacklevel=3,
        )
        arch = arch[0]
    if _is_width_list(arch):
        widths = dict(pi=list(arch), vf=list(arch))  # type: ignore[call-overload]
    elif isinstance(arch, dict) and set(arch) <= {"pi", "vf"} and all(_is_width_list(w) for w in arch.values()):
        widths = dict(pi=list(arch.get("pi", [])), vf=list(arch.get("vf", [])))
    else:
        raise ValueError(
            "net_arch must be a list of hidden layer widths (integers >= 1) for both networks, or dict(pi=[...], vf=[...]) "
            "with such a list for the actor (pi) and the critic, the state value (vf), either left out for no hidden "
            f"layer; got {net_arch!r}"
        )
    return {name: [int(w) for w in layer_widths] for name, layer_widths in widths.items()}


def _mlp(
    in_dim: int,
    hidden: list[int],
    out_dim: int,
    activation_fn: type[nn.Module],
    layer_norm: bool = False,
    features_extractor: nn.Module | None = None,
) -> nn.Sequential:
    # a features extractor is the network's first module: every forward pass and optimiser step sees it
    layers: list[nn.Module] = [] if features_extractor is None else [features_extractor]
    for width in hidden:
        layers.append(nn.Linear(in_dim, width))
        if layer_norm:
            # parameter-free: no learned gain or bias
            layers.append(nn.LayerNorm(width, elementwise_affine=False))
        layers.append(activation_fn())
        in_dim = width
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


def sparse_init_(weight: th.Tensor, sparsity: float, rounding: str = "down") -> None:
    """
    Sparse initialisation: U(-1/sqrt(fan_in), 1/sqrt(fan_in)), then for each output unit (row) the
    fraction ``sparsity`` of its input weights set to zero, at random places.

    :param weight: a linear layer's weight, shape (fan_out, fan_in), changed in place
    :param sparsity: the fraction of zeros per row, in [0, 1)
    :param rounding: the number of zeros ``sparsity * fan_in`` rounded ``"down"`` or ``"up"`` (stream
        AC(lambda)'s reference code: with 12 inputs and sparsity 0.9, 10 zeros down, 11 up)
    """
    fan_out, fan_in = weight.shape
    bound = 1.0 / np.sqrt(fan_in)
    n_zeros = int(sparsity * fan_in) if rounding == "down" else math.ceil(sparsity * fan_in)
    with th.no_grad():
        weight.uniform_(-bound, bound)
        if n_zeros > 0:
            zeros = th.rand(fan_out, fan_in).argsort(dim=1)[:, :n_zeros]
            weight.scatter_(1, zeros, 0.0)


class OnlineActorCriticPolicy(BasePolicy):
    """
    Separate actor and critic MLPs, each with its own optimiser.

    The actor outputs the mean of a Gaussian exploration policy, squashed into the action box
    (tanh, then affine to [low, high]) unless ``squash_mean=False``; its standard deviation is
    scheduled by the algorithm (``exploration_std``), or, with ``learn_std=True``, a second head of
    the actor: softplus(z(s)) times the box's half range. The critic outputs the state value V(s).

    :param observation_space: observation space (a ``Box``)
    :param action_space: action space (a ``Box`` with finite bounds)
    :param actor_lr_schedule: learning-rate schedule of the actor
    :param critic_lr_schedule: learning-rate schedule of the critic
    :param net_arch: hidden layer widths in SB3's forms (:func:`network_widths`): one list for both
        networks, or ``dict(pi=[...], vf=[...])`` (a network left out has no hidden layer); None: 400-300
    :param activation_fn: activation function between hidden layers
    :param normalize_observations: how observations are mapped to the networks' input: True or
        ``"bounds"``, each dimension with real bounds (finite, distinct, within
        +-``MAX_SCALED_BOUND``; see :func:`observation_scaling`) to [-1, 1]; ``"running"``, by a running
        mean and variance that the algorithm updates with every observation (the arithmetic of SB3's
        ``VecNormalize``: (x - mean) / sqrt(var + 1e-8) clipped to +-10; saved with the model, frozen
        outside ``learn()``); False or ``"none"``: as they are
    :param optimizer_class: optimiser class, one instance per network (``torch.optim.Adam`` or
        :class:`~sb3_tocla.common.obgd.ObGD`, the overshooting-bounded step, or any torch optimiser)
    :param optimizer_kwargs: keyword arguments of the optimiser, without the learning rate; for Adam
        and AdamW they update the defaults ``eps=0.01`` and ``fused=True`` (the latter only when
        neither ``fused`` nor ``foreach`` is given)
    :param exploration_std: standard deviation used by ``predict(deterministic=False)`` (unless learned)
    :param fast_updates: train with the compiled kernels of :mod:`sb3_tocla.common.fast_mlp` (the
        :class:`~sb3_tocla.common.learners.CompiledLearner`) when the
        networks and optimisers allow it (an MLP with ReLU or Tanh, ``torch.optim.Adam`` without weight
        decay or amsgrad, on the CPU); False: always use autograd and the optimisers' ``step()``
    :param layer_norm: layer normalisation without learned parameters after each hidden linear layer,
        before the activation
    :param init_sparsity: None: Xavier-uniform weights; a fraction in [0, 1): sparse initialisation of
        every linear layer, heads included (U(+-1/sqrt(fan_in)), then that fraction of each output
        unit's input weights set to zero); biases start at 0 either way
    :param sparse_rounding: how ``init_sparsity`` times a unit's inputs becomes its number of zeros:
        ``"down"`` or ``"up"`` (as stream AC(lambda)'s reference code; see :func:`sparse_init_`)
    :param raw_last_dims: with ``normalize_observations="running"``, the last this many observation
        dimensions are left out of the running statistics and reach the networks as they are (a
        time feature's, which stream AC(lambda)'s reference appends after normalisation); 0: none
    :param learn_std: the actor learns a state-dependent standard deviation (a softplus head); only
        for the policy-gradient algorithms (AC, FAC, StreamAC)
    :param squash_mean: squash the mean into the action box with tanh (True), or map the actor's
        output to the box affinely, without tanh, and clip the actions (False: a mean that cannot
        saturate)
    :param critic_optimizer_kwargs: keyword arguments of the critic's optimiser that differ from
        ``optimizer_kwargs`` (for example ObGD's ``kappa``)
    :param features_extractor_class: SB3's features extractor between the (scaled) observation and the
        networks: ``FlattenExtractor`` (the default: the flat observation itself), or a
        ``BaseFeaturesExtractor`` subclass, of which the actor and the critic each get their own
        instance, trained with that network (the networks then train with autograd, not the compiled kernels)
    :param features_extractor_kwargs: keyword arguments of the features extractor
    :param normalize_images: SB3's image scaling; the observations are flat Boxes, never images, so
        it changes nothing (accepted so that SB3's saved policies load)
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        actor_lr_schedule: Schedule,
        critic_lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_observations: bool | str = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        exploration_std: float = 1.0,
        fast_updates: bool = True,
        layer_norm: bool = False,
        init_sparsity: float | None = None,
        sparse_rounding: str = "down",
        raw_last_dims: int = 0,
        learn_std: bool = False,
        squash_mean: bool = True,
        critic_optimizer_kwargs: dict[str, Any] | None = None,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = False,
    ) -> None:
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(f"observation_space must be a flat Box (shape (n,)), got {observation_space}")
        if optimizer_kwargs is not None and not isinstance(optimizer_kwargs, dict):
            raise ValueError(f"optimizer_kwargs must be None or a dict, got {optimizer_kwargs!r}")
        if critic_optimizer_kwargs is not None and not isinstance(critic_optimizer_kwargs, dict):
            raise ValueError(f"critic_optimizer_kwargs must be None or a dict, got {critic_optimizer_kwargs!r}")
        if optimizer_class in (th.optim.Adam, th.optim.AdamW):
            # the fused kernel: the same update as the default one, in one pass over the parameters
            optimizer_kwargs = dict(optimizer_kwargs or {})
            optimizer_kwargs.setdefault("eps", DEFAULT_ADAM_EPS)
            if "fused" not in optimizer_kwargs and "foreach" not in optimizer_kwargs:
                optimizer_kwargs["fused"] = True  # torch refuses fused together with foreach
        if not (isinstance(features_extractor_class, type) and issubclass(features_extractor_class, BaseFeaturesExtractor)):
            raise ValueError(
                "features_extractor_class must be SB3's FlattenExtractor (the default) or another subclass of "
                f"stable_baselines3.common.torch_layers.BaseFeaturesExtractor, got {features_extractor_class!r}"
            )
        if features_extractor_kwargs is not None and not isinstance(features_extractor_kwargs, dict):
            raise ValueError(f"features_extractor_kwargs must be None or a dict, got {features_extractor_kwargs!r}")
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=normalize_images,
        )
        net_arch = network_widths(net_arch)
        if not (isinstance(activation_fn, type) and issubclass(activation_fn, nn.Module)):
            raise ValueError(f"activation_fn must be a torch.nn.Module class such as torch.nn.ReLU, got {activation_fn!r}")
        if not (isinstance(optimizer_class, type) and issubclass(optimizer_class, th.optim.Optimizer)):
            raise ValueError(f"optimizer_class must be a torch.optim.Optimizer class, got {optimizer_class!r}")
        if not any(
            normalize_observations is v or (isinstance(v, str) and normalize_observations == v)
            for v in OBSERVATION_NORMALIZATIONS
        ):
            raise ValueError(
                f"normalize_observations must be True, False, 'bounds', 'running' or 'none', got {normalize_observations!r}"
            )
        for name, flag in (
            ("fast_updates", fast_updates),
            ("layer_norm", layer_norm),
            ("learn_std", learn_std),
            ("squash_mean", squash_mean),
        ):
            if not isinstance(flag, (bool, np.bool_)):
                raise ValueError(f"{name} must be True or False, got {flag!r}")
        if init_sparsity is not None and (
            isinstance(init_sparsity, (bool, np.bool_))
            or not isinstance(init_sparsity, (int, float, np.floating, np.integer))
            or not 0.0 <= init_sparsity < 1.0
        ):
            raise ValueError(f"init_sparsity must be None or a number in [0, 1), got {init_sparsity!r}")
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.normalize_observations = normalize_observations
        self.exploration_std = exploration_std
        self.fast_updates = bool(fast_updates)
        self.layer_norm = bool(layer_norm)
        self.init_sparsity = init_sparsity
        if sparse_rounding not in ("down", "up"):
            raise ValueError(f"sparse_rounding must be 'down' or 'up', got {sparse_rounding!r}")
        self.sparse_rounding = sparse_rounding
        self.learn_std = bool(learn_std)
        self.squash_mean = bool(squash_mean)
        self.critic_optimizer_kwargs = critic_optimizer_kwargs

        obs_dim = int(observation_space.shape[0])
        act_dim = int(np.prod(action_space.shape))
        # the flat observation needs no extractor; any other extractor is built once per network
        extractors = [None, None]
        if features_extractor_class is not FlattenExtractor:
            extractors = [self.make_features_extractor() for _ in range(2)]
        in_dim = obs_dim if extractors[0] is None else int(extractors[0].features_dim)
        self.actor = _mlp(in_dim, net_arch["pi"], act_dim, activation_fn, self.layer_norm, extractors[0])
        self.critic = _mlp(in_dim, net_arch["vf"], 1, activation_fn, self.layer_norm, extractors[1])
        #: the standard deviation head, on the actor's last hidden layer (None: the std is scheduled)
        self.actor_std = nn.Linear(net_arch["pi"][-1] if net_arch["pi"] else in_dim, act_dim) if self.learn_std else None
        extractor_modules = {id(m) for e in extractors if e is not None for m in e.modules()}
        for module in self.modules():
            # an extractor keeps its own initialisation
            if isinstance(module, nn.Linear) and id(module) not in extractor_modules:
                if init_sparsity is None:
                    nn.init.xavier_uniform_(module.weight)
                else:
                    sparse_init_(module.weight, float(init_sparsity), sparse_rounding)
                nn.init.zeros_(module.bias)

        #: "bounds", "running" or "none"
        self.observation_normalization = {True: "bounds", False: "none"}.get(normalize_observations, normalize_observations)  # type: ignore[call-overload]
        scale, offset, scaled = observation_scaling(observation_space.low, observation_space.high)
        if self.observation_normalization != "bounds":
            scale, offset, scaled = np.ones_like(scale), np.zeros_like(offset), np.ones_like(scaled)
        #: the indices of the observation dimensions passed unscaled although bound scaling is on
        self.unscaled_dimensions = np.flatnonzero(~scaled).tolist()
        self.register_buffer("obs_scale", th.as_tensor(scale, dtype=th.float32), persistent=False)
        self.register_buffer("obs_offset", th.as_tensor(offset, dtype=th.float32), persistent=False)
        self.obs_scale_np = scale.astype(np.float32)
        self.obs_offset_np = offset.astype(np.float32)
        if (
            isinstance(raw_last_dims, (bool, np.bool_))
            or not isinstance(raw_last_dims, (int, np.integer))
            or not 0 <= raw_last_dims < obs_dim
            or (raw_last_dims and self.observation_normalization != "running")
        ):
            raise ValueError(
                f"raw_last_dims must be an int in [0, {obs_dim}) (the observation's dimensions), and 0 unless "
                f"normalize_observations='running', got {raw_last_dims!r} with {self.observation_normalization!r}"
            )
        #: the last dimensions the running statistics leave out; the others are normalised
        self.raw_last_dims = int(raw_last_dims)
        self.normalized_dims = obs_dim - self.raw_last_dims
        if self.observation_normalization == "running":
            # saved with the model (persistent buffers), updated by the algorithm during learn(); those of
            # the raw last dimensions stay at mean 0 and variance 1
            self.register_buffer("obs_mean", th.zeros(obs_dim, dtype=th.float64))
            self.register_buffer("obs_var", th.ones(obs_dim, dtype=th.float64))
            self.register_buffer("obs_count", th.tensor(1e-4, dtype=th.float64))
        # flat, as the actor's output: an action Box of another shape is flattened for the networks, and
        # predict() and the loop reshape the actions to it for the env (as SAC and TD3 do)
        low, high = action_space.low.ravel(), action_space.high.ravel()
        self.register_buffer("action_low", th.as_tensor(low, dtype=th.float32), persistent=False)
        half_range = (high.astype(np.float64) - low) / 2.0
        self.register_buffer("action_half_range", th.as_tensor(half_range, dtype=th.float32), persistent=False)
        self.register_buffer("action_high", th.as_tensor(high, dtype=th.float32), persistent=False)

        actor_parameters = list(self.actor.parameters())
        if self.actor_std is not None:
            actor_parameters += list(self.actor_std.parameters())
        self.actor_optimizer = self.optimizer_class(actor_parameters, lr=actor_lr_schedule(1.0), **self.optimizer_kwargs)
        self.critic_optimizer = self.optimizer_class(
            self.critic.parameters(),
            lr=critic_lr_schedule(1.0),
            **{**self.optimizer_kwargs, **(critic_optimizer_kwargs or {})},
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                net_arch=self.net_arch,
                activation_fn=self.activation_fn,
                normalize_observations=self.normalize_observations,
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
                exploration_std=self.exploration_std,
                fast_updates=self.fast_updates,
                layer_norm=self.layer_norm,
                init_sparsity=self.init_sparsity,
                sparse_rounding=self.sparse_rounding,
                raw_last_dims=self.raw_last_dims,
                learn_std=self.learn_std,
                squash_mean=self.squash_mean,
                critic_optimizer_kwargs=self.critic_optimizer_kwargs,
                features_extractor_class=self.features_extractor_class,
                features_extractor_kwargs=self.features_extractor_kwargs,
                # the optimisers' current rates (not SB3's placeholder 0, which ObGD refuses): a policy
                # saved on its own and loaded has the step sizes it had
                actor_lr_schedule=ConstantSchedule(float(self.actor_optimizer.param_groups[0]["lr"])),
                critic_lr_schedule=ConstantSchedule(float(self.critic_optimizer.param_groups[0]["lr"])),
            )
        )
        return data

    def set_training_mode(self, mode: bool) -> None:
        """
        Put the networks in training or evaluation mode, only where a module is not in it already.
        ``predict`` calls this at every call, and ``nn.Module.train`` sets the flag of every submodule
        anew, which was about a quarter of a ``predict`` call's time (``benchmarks/predict_speed.py``).

        :param mode: True for training mode, False for evaluation mode
        """
        if any(module.training != mode for module in self.modules()):
            self.train(mode)

    def __getstate__(self) -> dict[str, Any]:
        state = super().__getstate__()
        # numpy views of the tensors: a copy or a pickle would hold copies, not views
        state.pop("_observation_moments", None)
        return state

    def update_observation_statistics(self, obs: np.ndarray) -> None:
        """
        Merge a batch of raw observations into the running statistics (``normalize_observations="running"``).

        :param obs: raw observations, shape (n, obs_dim)
        """
        buffers = self._buffers  # by name: nn.Module's attribute lookup is slow, and this runs at every step
        arrays = [buffers["obs_mean"], buffers["obs_var"], buffers["obs_count"]]
        kept = self.__dict__.get("_observation_moments")
        d = self.normalized_dims
        if d < obs.shape[1]:
            obs = obs[:, :d]  # the raw last dimensions have no statistics
        if kept is not None and all(a is b for a, b in zip(kept[0], arrays, strict=True)):
            kept[1].update(obs)  # the views of the same tensors
        elif arrays[0].device.type == "cpu":
            # in place, through views of the tensors (kept while the tensors are the same)
            mean, var, count = (t.numpy() for t in arrays)
            kept = (arrays, RunningMoments(arrays=(mean[:d], var[:d], count)))
            self.__dict__["_observation_moments"] = kept
            kept[1].update(obs)
        else:
            copies = tuple(t.cpu().numpy() for t in arrays)
            RunningMoments(arrays=(copies[0][:d], copies[1][:d], copies[2])).update(obs)
            for tensor, copy in zip(arrays, copies, strict=True):
                tensor.copy_(th.as_tensor(copy))

    def scale_observation(self, obs: th.Tensor) -> th.Tensor:
        """Map raw observations to the network input (see ``normalize_observations``)."""
        if self.observation_normalization == "running":
            normalized = (obs.double() - self.obs_mean) / th.sqrt(self.obs_var + EPSILON)
            return normalized.clamp(-CLIP, CLIP).float()
        return obs.float() * self.obs_scale + self.obs_offset

    def _box(self, output: th.Tensor) -> th.Tensor:
        if self.squash_mean:
            return self.action_low + (th.tanh(output) + 1.0) * self.action_half_range
        return self.action_low + (output + 1.0) * self.action_half_range

    def actor_mean(self, features: th.Tensor) -> th.Tensor:
        """The mean action mu(s) (inside the action box when squashed), from scaled observations."""
        return self._box(self.actor(features))

    def actor_distribution(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor | None]:
        """
        The mean mu(s) and, with ``learn_std``, the standard deviation sigma(s), from scaled observations.

        :param features: scaled observations, shape (n, obs_dim)
        :return: mu, shape (n, act_dim), and sigma of the same shape (None where it is scheduled)
        """
        if self.actor_std is None:
            return self.actor_mean(features), None
        hidden = self.actor[:-1](features)
        std = nn.functional.softplus(self.actor_std(hidden)) * self.action_half_range
        return self._box(self.actor[-1](hidden)), std

    def value(self, features: th.Tensor) -> th.Tensor:
        """The state value V(s), shape (batch,), from scaled observations."""
        return self.critic(features).squeeze(-1)

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        mean, std = self.actor_distribution(self.scale_observation(observation))  # type: ignore[arg-type]
        if not deterministic:
            mean = mean + (self.exploration_std if std is None else std) * th.randn_like(mean)
        if not self.squash_mean:
            mean = th.minimum(th.maximum(mean, self.action_low), self.action_high)
        return mean

    def predict_values(self, obs: th.Tensor) -> th.Tensor:
        """V(s) for raw observations, shape (batch,)."""
        return self.value(self.scale_observation(obs))
