"""The actor-critic policy shared by AC, CACLA, FAC and TOCLA: two separate MLPs, two optimisers."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

__all__ = ["DEFAULT_ADAM_EPS", "MAX_SCALED_BOUND", "OnlineActorCriticPolicy", "observation_scaling"]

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


def _mlp(in_dim: int, hidden: list[int], out_dim: int, activation_fn: type[nn.Module]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(in_dim, width), activation_fn()]
        in_dim = width
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class OnlineActorCriticPolicy(BasePolicy):
    """
    Separate actor and critic MLPs, each with its own optimiser.

    The actor outputs the mean of a Gaussian exploration policy, squashed into the action box
    (tanh, then affine to [low, high]); its standard deviation is not learned but scheduled by the
    algorithm (``exploration_std``). The critic outputs the state value V(s).

    :param observation_space: observation space (a ``Box``)
    :param action_space: action space (a ``Box`` with finite bounds)
    :param actor_lr_schedule: learning-rate schedule of the actor
    :param critic_lr_schedule: learning-rate schedule of the critic
    :param net_arch: hidden layer widths, ``dict(pi=[...], vf=[...])``, or one list for both
    :param activation_fn: activation function between hidden layers
    :param normalize_observations: scale each observation dimension with real bounds to [-1, 1]
        (finite, distinct, within +-``MAX_SCALED_BOUND``; see :func:`observation_scaling`)
    :param optimizer_class: optimiser class, one instance per network
    :param optimizer_kwargs: keyword arguments of the optimiser, without the learning rate; for Adam
        and AdamW they update the defaults ``eps=0.01`` and ``fused=True`` (the latter only when
        neither ``fused`` nor ``foreach`` is given)
    :param exploration_std: standard deviation used by ``predict(deterministic=False)``
    :param fast_updates: train with the compiled kernels of :mod:`sb3_tocla.common.fast_mlp` (the
        :class:`~sb3_tocla.common.learners.CompiledLearner`) when the
        networks and optimisers allow it (an MLP with ReLU or Tanh, ``torch.optim.Adam`` without weight
        decay or amsgrad, on the CPU); False: always use autograd and the optimisers' ``step()``
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        actor_lr_schedule: Schedule,
        critic_lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_observations: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        exploration_std: float = 1.0,
        fast_updates: bool = True,
    ) -> None:
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(f"observation_space must be a flat Box (shape (n,)), got {observation_space}")
        if optimizer_kwargs is not None and not isinstance(optimizer_kwargs, dict):
            raise ValueError(f"optimizer_kwargs must be None or a dict, got {optimizer_kwargs!r}")
        if optimizer_class in (th.optim.Adam, th.optim.AdamW):
            # the fused kernel: the same update as the default one, in one pass over the parameters
            optimizer_kwargs = dict(optimizer_kwargs or {})
            optimizer_kwargs.setdefault("eps", DEFAULT_ADAM_EPS)
            if "fused" not in optimizer_kwargs and "foreach" not in optimizer_kwargs:
                optimizer_kwargs["fused"] = True  # torch refuses fused together with foreach
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=False,
        )
        if net_arch is None:
            net_arch = dict(pi=[400, 300], vf=[400, 300])
        if isinstance(net_arch, (list, tuple)):
            net_arch = dict(pi=list(net_arch), vf=list(net_arch))
        if (
            not isinstance(net_arch, dict)
            or set(net_arch) != {"pi", "vf"}
            or not all(
                isinstance(widths, (list, tuple))
                and all(isinstance(w, (int, np.integer)) and not isinstance(w, bool) and w >= 1 for w in widths)
                for widths in net_arch.values()
            )
        ):
            raise ValueError(
                "net_arch must be a list of hidden layer widths (integers >= 1) or dict(pi=[...], vf=[...]) of "
                f"two such lists, got {net_arch!r}"
            )
        if not (isinstance(activation_fn, type) and issubclass(activation_fn, nn.Module)):
            raise ValueError(f"activation_fn must be a torch.nn.Module class such as torch.nn.ReLU, got {activation_fn!r}")
        if not (isinstance(optimizer_class, type) and issubclass(optimizer_class, th.optim.Optimizer)):
            raise ValueError(f"optimizer_class must be a torch.optim.Optimizer class, got {optimizer_class!r}")
        if not isinstance(fast_updates, bool):
            raise ValueError(f"fast_updates must be True or False, got {fast_updates!r}")
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.normalize_observations = normalize_observations
        self.exploration_std = exploration_std
        self.fast_updates = fast_updates

        obs_dim = int(observation_space.shape[0])
        act_dim = int(np.prod(action_space.shape))
        self.actor = _mlp(obs_dim, net_arch["pi"], act_dim, activation_fn)
        self.critic = _mlp(obs_dim, net_arch["vf"], 1, activation_fn)
        for module in self.modules():
            if isinstance(module, nn.Linear):
                nn.init.xavier_uniform_(module.weight)
                nn.init.zeros_(module.bias)

        scale, offset, scaled = observation_scaling(observation_space.low, observation_space.high)
        if not normalize_observations:
            scale, offset, scaled = np.ones_like(scale), np.zeros_like(offset), np.zeros_like(scaled)
        #: the indices of the observation dimensions passed unscaled although normalize_observations is on
        self.unscaled_dimensions = np.flatnonzero(~scaled).tolist() if normalize_observations else []
        self.register_buffer("obs_scale", th.as_tensor(scale, dtype=th.float32), persistent=False)
        self.register_buffer("obs_offset", th.as_tensor(offset, dtype=th.float32), persistent=False)
        self.obs_scale_np = scale.astype(np.float32)
        self.obs_offset_np = offset.astype(np.float32)
        self.register_buffer("action_low", th.as_tensor(action_space.low, dtype=th.float32), persistent=False)
        half_range = (action_space.high.astype(np.float64) - action_space.low) / 2.0
        self.register_buffer("action_half_range", th.as_tensor(half_range, dtype=th.float32), persistent=False)

        self.actor_optimizer = self.optimizer_class(
            self.actor.parameters(), lr=actor_lr_schedule(1.0), **self.optimizer_kwargs
        )
        self.critic_optimizer = self.optimizer_class(
            self.critic.parameters(), lr=critic_lr_schedule(1.0), **self.optimizer_kwargs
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
                actor_lr_schedule=self._dummy_schedule,
                critic_lr_schedule=self._dummy_schedule,
            )
        )
        return data

    def scale_observation(self, obs: th.Tensor) -> th.Tensor:
        """Map raw observations to the network input (finite bounds to [-1, 1])."""
        return obs.float() * self.obs_scale + self.obs_offset

    def actor_mean(self, features: th.Tensor) -> th.Tensor:
        """The mean action mu(s) inside the action box, from scaled observations."""
        return self.action_low + (th.tanh(self.actor(features)) + 1.0) * self.action_half_range

    def value(self, features: th.Tensor) -> th.Tensor:
        """The state value V(s), shape (batch,), from scaled observations."""
        return self.critic(features).squeeze(-1)

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        mean = self.actor_mean(self.scale_observation(observation))  # type: ignore[arg-type]
        if deterministic:
            return mean
        return mean + self.exploration_std * th.randn_like(mean)

    def predict_values(self, obs: th.Tensor) -> th.Tensor:
        """V(s) for raw observations, shape (batch,)."""
        return self.value(self.scale_observation(obs))
