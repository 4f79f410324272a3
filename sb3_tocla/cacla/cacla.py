"""CACLA: Continuous Actor-Critic Learning Automation (TD(0) critic, CACLA actor)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_tocla.cacla.policies import MlpPolicy
from sb3_tocla.common.actor_rules import cacla_weights, variance_scaled_repeats
from sb3_tocla.common.lambda_return import OneStepReturn
from sb3_tocla.common.online import OnlineActorCritic
from sb3_tocla.common.policies import OnlineActorCriticPolicy


class CACLA(OnlineActorCritic):
    """
    CACLA, the Continuous Actor-Critic Learning Automation (van Hasselt and Wiering, 2007).

    Same TD(0) critic as :class:`~sb3_tocla.AC`; the actor moves toward the action taken only when
    it turned out better than expected: if delta_t > 0, one step on 0.5 ||mu(S_t) - A_t||^2 (the size
    of delta_t does not matter, unless ``variance_scaled``).

    :param policy: the policy model to use (``"MlpPolicy"`` or a policy class)
    :param env: the environment to learn from (if registered in Gym, can be str)
    :param actor_learning_rate: Adam step size of the actor, a float or a schedule of the
        remaining progress (default: the paper's Table III value)
    :param critic_learning_rate: Adam step size of the critic (default: Table III)
    :param gamma: discount factor, in [0, 1]
    :param variance_scaled: CACLA+Var: repeat the actor step ceil(delta / sqrt(var)) times, with var a
        running average of delta^2 (van Hasselt and Wiering, 2007)
    :param exploration_std: initial standard deviation sigma of the Gaussian exploration noise
    :param exploration_decay: per finished episode, sigma <- max(exploration_std_min, sigma * decay)
    :param exploration_std_min: the floor of sigma
    :param normalize_observations: scale each observation dimension with finite bounds to [-1, 1]
    :param stats_window_size: window size for the rollout logging, in episodes
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments passed to the policy on creation
    :param verbose: verbosity level: 0 no output, 1 info messages, 2 debug messages
    :param seed: seed for the pseudo random generators
    :param device: device (cpu, cuda, ...) on which the code should be run
    :param _init_setup_model: whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    _logs_update_fraction: ClassVar[bool] = True

    def __init__(
        self,
        policy: str | type[OnlineActorCriticPolicy] = "MlpPolicy",
        env: GymEnv | str | None = None,
        actor_learning_rate: float | Schedule = 4.333557417e-3,
        critic_learning_rate: float | Schedule = 7.373596187e-4,
        gamma: float = 0.99,
        variance_scaled: bool = False,
        exploration_std: float = 1.0,
        exploration_decay: float = 0.9995,
        exploration_std_min: float = 0.1,
        normalize_observations: bool = True,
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
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        self.variance_scaled = variance_scaled
        self._delta_variance = 1.0
        if _init_setup_model:
            self._setup_model()

    def _make_return_estimator(self) -> OneStepReturn:
        # critic target: R_{t+1} + gamma V(S_{t+1})
        return OneStepReturn(self.gamma)

    def _train_actor(self, obs: np.ndarray, actions: np.ndarray, advantages: np.ndarray, stds: np.ndarray) -> None:
        # CACLA: where delta > 0, move mu(S) toward the action that did better than expected
        if not self.variance_scaled:
            self._actor_step(obs, actions, cacla_weights(advantages))
            return
        repeats, self._delta_variance = variance_scaled_repeats(advantages, self._delta_variance)
        for r in range(int(repeats.max(initial=0))):
            self._actor_step(obs, actions, (repeats > r).astype(np.float64))
