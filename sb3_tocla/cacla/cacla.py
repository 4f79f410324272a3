"""CACLA: Continuous Actor-Critic Learning Automation (TD(0) critic, CACLA actor)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_tocla.cacla.policies import MlpPolicy
from sb3_tocla.common.actor_replay import ActorReplay
from sb3_tocla.common.actor_rules import cacla_weights, variance_scaled_repeats
from sb3_tocla.common.critic_replay import TransitionReplay
from sb3_tocla.common.lambda_return import OneStepReturn
from sb3_tocla.common.online import OnlineActorCritic
from sb3_tocla.common.policies import OnlineActorCriticPolicy

#: the values of ``actor_update``
ACTOR_UPDATES = ("online", "episode_replay")
#: the values of ``critic_update``
CRITIC_UPDATES = ("online", "episode_replay")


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
    :param actor_update: ``"online"``: the actor steps at every transition, as the paper's equations
        say; ``"episode_replay"``: the variant of the paper's authors' code, where the samples go to a
        replay buffer and the actor learns only at each episode end (see ``replay_*``)
    :param critic_update: ``"online"``: the TD(0) critic steps at every transition; ``"episode_replay"``:
        the paper's authors' code again, where the transitions go to a replay buffer and, at each
        episode end and before the actor's replay, the critic takes ``replay_gradient_steps`` minibatch
        steps of ``replay_batch_size`` transitions on MSE(V(S), R + gamma V(S')), the target recomputed
        and held fixed. delta, for the actor, is then that of the critic as it was at the step
    :param replay_buffer_size: ``"episode_replay"``: the samples kept (the latest ones)
    :param replay_gradient_steps: ``"episode_replay"``: the minibatch steps at each episode end
    :param replay_batch_size: ``"episode_replay"``: the samples drawn, with replacement, for each step;
        for the actor, those with delta > 0 form its loss MSE(mu(S), A)
    :param replay_max_grad_norm: ``"episode_replay"``: the actor's gradient norm is clipped to this
    :param exploration_std: initial standard deviation sigma of the Gaussian exploration noise
    :param exploration_decay: per finished episode, sigma <- max(exploration_std_min, sigma * decay)
    :param exploration_std_min: the floor of sigma
    :param normalize_observations: scale each observation dimension with finite bounds to [-1, 1]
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
    _logs_update_fraction: ClassVar[bool] = True

    def __init__(
        self,
        policy: str | type[OnlineActorCriticPolicy] = "MlpPolicy",
        env: GymEnv | str | None = None,
        actor_learning_rate: float | Schedule = 4.333557417e-3,
        critic_learning_rate: float | Schedule = 7.373596187e-4,
        gamma: float = 0.99,
        variance_scaled: bool = False,
        actor_update: str = "online",
        critic_update: str = "online",
        replay_buffer_size: int = 4000,
        replay_gradient_steps: int = 100,
        replay_batch_size: int = 32,
        replay_max_grad_norm: float = 1.0,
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
            _init_setup_model=False,
        )
        if actor_update not in ACTOR_UPDATES:
            raise ValueError(f"actor_update must be one of {ACTOR_UPDATES}, got {actor_update!r}")
        if critic_update not in CRITIC_UPDATES:
            raise ValueError(f"critic_update must be one of {CRITIC_UPDATES}, got {critic_update!r}")
        if actor_update == "episode_replay" and variance_scaled:
            raise ValueError("variance_scaled applies to actor_update='online' only")
        for name, value in (
            ("replay_buffer_size", replay_buffer_size),
            ("replay_gradient_steps", replay_gradient_steps),
            ("replay_batch_size", replay_batch_size),
        ):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if not isinstance(replay_max_grad_norm, (int, float)) or not replay_max_grad_norm > 0:
            raise ValueError(f"replay_max_grad_norm must be a positive number, got {replay_max_grad_norm!r}")
        self.variance_scaled = variance_scaled
        self.actor_update = actor_update
        self.critic_update = critic_update
        self.replay_buffer_size = int(replay_buffer_size)
        self.replay_gradient_steps = int(replay_gradient_steps)
        self.replay_batch_size = int(replay_batch_size)
        self.replay_max_grad_norm = float(replay_max_grad_norm)
        self._delta_variance = 1.0
        self._actor_replay: ActorReplay | None = None
        self._replay_rng = np.random.default_rng(None if seed is None else [seed, 1])
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        if self.actor_update == "episode_replay" and self._actor_replay is None:
            obs_dim = int(np.prod(self.observation_space.shape))
            act_dim = int(np.prod(self.action_space.shape))
            self._actor_replay = ActorReplay(self.replay_buffer_size, obs_dim, act_dim)
        if self.critic_update == "episode_replay" and self._critic_replay is None:
            self._critic_replay = TransitionReplay(self.replay_buffer_size, int(np.prod(self.observation_space.shape)))

    def set_random_seed(self, seed: int | None = None) -> None:
        """
        Seed python, numpy, torch, the action space, the env, the exploration noise and the replay draws.

        :param seed: the seed; None leaves the generators as they are
        """
        super().set_random_seed(seed)
        if seed is not None:
            self._replay_rng = np.random.default_rng([seed, 1])

    def _make_return_estimator(self) -> OneStepReturn:
        # critic target: R_{t+1} + gamma V(S_{t+1})
        return OneStepReturn(self.gamma)

    def _train_actor(self, obs: np.ndarray, actions: np.ndarray, advantages: np.ndarray, stds: np.ndarray) -> None:
        # CACLA: where delta > 0, move mu(S) toward the action that did better than expected
        if self._actor_replay is not None:
            self._actor_replay.add(obs.reshape(len(obs), -1), actions, advantages)  # learned from at the episode end
            return
        if not self.variance_scaled:
            self._actor_step(obs, actions, cacla_weights(advantages))
            return
        repeats, self._delta_variance = variance_scaled_repeats(advantages, self._delta_variance)
        for r in range(int(repeats.max(initial=0))):
            self._actor_step(obs, actions, (repeats > r).astype(np.float64))

    def _on_episode_end(self, env_index: int) -> None:
        # the authors' variant: the critic's minibatch steps on replayed transitions, then the actor's
        # on MSE(mu(S), A) over replayed samples with delta > 0
        if self._critic_replay is not None:
            for _ in range(self.replay_gradient_steps):
                batch = self._critic_replay.sample(self._replay_rng, self.replay_batch_size)
                if batch is not None:
                    self._critic_replay_step(*batch)
        if self._actor_replay is None:
            return
        for _ in range(self.replay_gradient_steps):
            batch = self._actor_replay.sample_positive(self._replay_rng, self.replay_batch_size)
            if batch is not None:
                self._clipped_actor_step(*batch, max_grad_norm=self.replay_max_grad_norm)
