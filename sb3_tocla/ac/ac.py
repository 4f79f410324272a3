"""AC: the one-step actor-critic (TD(0) critic, Gaussian policy-gradient actor)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_tocla.ac.policies import MlpPolicy
from sb3_tocla.common.actor_rules import policy_gradient_weights
from sb3_tocla.common.lambda_return import OneStepReturn
from sb3_tocla.common.online import OnlineActorCritic
from sb3_tocla.common.policies import OnlineActorCriticPolicy


class AC(OnlineActorCritic):
    """
    One-step actor-critic (Sutton and Barto, 2018, section 13.5), as in the TOCLA paper.

    Every step, with delta_t = R_{t+1} + gamma V(S_{t+1}) - V(S_t) (V(S_{t+1}) = 0 at a termination,
    and by default at a time-limit truncation too; bootstrapped there with ``bootstrap_time_limits=True``):

    - critic: one step on 0.5 delta_t^2, the target held fixed;
    - actor: one step on -delta_t log N(A_t; mu(S_t), sigma^2), delta_t held fixed, with A_t the
      sampled action mu(S_t) + N(0, sigma^2) (the env receives it clipped to the action box).

    :param policy: the policy model to use (``"MlpPolicy"`` or a policy class)
    :param env: the environment to learn from (if registered in Gym, can be str)
    :param actor_learning_rate: Adam step size of the actor, a float or a schedule of the
        remaining progress (default: the paper's Table III value)
    :param critic_learning_rate: Adam step size of the critic (default: Table III)
    :param gamma: discount factor, in [0, 1]
    :param exploration_std: initial standard deviation sigma of the Gaussian exploration noise
    :param exploration_decay: per finished episode, sigma <- max(exploration_std_min, sigma * decay)
    :param exploration_std_min: the floor of sigma
    :param normalize_observations: scale each observation dimension with real bounds (finite and within
        +-1e6; larger ones stand for "unbounded") to [-1, 1]
    :param bootstrap_time_limits: at a time-limit truncation, treat the end as terminal, V = 0 (False,
        the default: as the paper's authors' code did, and what learns best on MountainCarContinuous-v0,
        docs/reproduction.md), or bootstrap the critic's target from V(S_T) (True: SB3's convention,
        right where the time limit is not part of the task)
    :param stats_window_size: window size for the rollout logging, in episodes
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments passed to the policy on creation
    :param verbose: verbosity level: 0 no output, 1 info messages, 2 debug messages
    :param seed: seed for the pseudo random generators
    :param device: device (cpu, cuda, ...) on which the code should be run
    :param _init_setup_model: whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    # the score of the sampled action A_t, not of the clipped one the env received
    _actor_learns_from: ClassVar[str] = "sampled"

    def __init__(
        self,
        policy: str | type[OnlineActorCriticPolicy] = "MlpPolicy",
        env: GymEnv | str | None = None,
        actor_learning_rate: float | Schedule = 5.309958359e-4,
        critic_learning_rate: float | Schedule = 8.687286902e-4,
        gamma: float = 0.99,
        exploration_std: float = 1.0,
        exploration_decay: float = 0.9995,
        exploration_std_min: float = 0.1,
        normalize_observations: bool = True,
        bootstrap_time_limits: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,
            env,
            actor_learning_rate,
            critic_learning_rate,
            gamma=gamma,
            exploration_std=exploration_std,
            exploration_decay=exploration_decay,
            exploration_std_min=exploration_std_min,
            normalize_observations=normalize_observations,
            bootstrap_time_limits=bootstrap_time_limits,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )

    def _make_return_estimator(self) -> OneStepReturn:
        # critic target: R_{t+1} + gamma V(S_{t+1})
        return OneStepReturn(self.gamma)

    def _actor_rule(self, obs: np.ndarray, actions: np.ndarray, advantages: np.ndarray, stds: np.ndarray) -> list[np.ndarray]:
        # -delta log N(A; mu, sigma^2) has the gradient of (delta / sigma^2) 0.5 ||mu - A||^2
        return [policy_gradient_weights(advantages, stds)]
