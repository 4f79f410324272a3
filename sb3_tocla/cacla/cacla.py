"""CACLA: Continuous Actor-Critic Learning Automation (TD(0) critic, CACLA actor).

The CACLA actor rule, with its options (CACLA+Var, the episode-end replay of the paper's authors'
code), is :class:`CaclaActor`, which TOCLA shares; the replay critic is CACLA's own.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_tocla.cacla.policies import MlpPolicy
from sb3_tocla.common.actor_rules import cacla_weights, variance_scaled_repeats
from sb3_tocla.common.checks import check_bool, check_integer, check_positive
from sb3_tocla.common.lambda_return import OneStepReturn
from sb3_tocla.common.learners import Learner
from sb3_tocla.common.online import OnlineActorCritic
from sb3_tocla.common.policies import OnlineActorCriticPolicy
from sb3_tocla.common.replay import ReplayBuffer

#: the values of ``actor_update``
ACTOR_UPDATES = ("online", "episode_replay")
#: the values of ``critic_update``
CRITIC_UPDATES = ("online", "episode_replay")


class CaclaActor:
    """
    Mixin of an :class:`~sb3_tocla.common.online.OnlineActorCritic` whose actor follows the CACLA
    rule: where delta > 0, one step on 0.5 ||mu(S) - A||^2 toward the executed action (CACLA+Var:
    repeated; ``actor_update="episode_replay"``: from a replay buffer at each episode end instead).
    """

    observation_space: spaces.Box
    action_space: spaces.Box
    policy: OnlineActorCriticPolicy
    device: th.device
    _learner: Learner | None

    def _set_cacla_actor(
        self,
        variance_scaled: bool,
        actor_update: str,
        replay_buffer_size: int,
        replay_gradient_steps: int,
        replay_batch_size: int,
        replay_max_grad_norm: float,
        seed: int | None,
    ) -> None:
        # the constructor's arguments (see CACLA and TOCLA), checked
        if actor_update not in ACTOR_UPDATES:
            raise ValueError(f"actor_update must be one of {ACTOR_UPDATES}, got {actor_update!r}")
        if actor_update == "episode_replay" and variance_scaled:
            raise ValueError("variance_scaled applies to actor_update='online' only")
        check_bool("variance_scaled", variance_scaled)
        check_integer("replay_buffer_size", replay_buffer_size, 1)
        check_integer("replay_gradient_steps", replay_gradient_steps, 1)
        check_integer("replay_batch_size", replay_batch_size, 1)
        check_positive("replay_max_grad_norm", replay_max_grad_norm)
        self.variance_scaled = variance_scaled
        self.actor_update = actor_update
        self.replay_buffer_size = int(replay_buffer_size)
        self.replay_gradient_steps = int(replay_gradient_steps)
        self.replay_batch_size = int(replay_batch_size)
        self.replay_max_grad_norm = float(replay_max_grad_norm)
        self._delta_variance = 1.0
        self._actor_replay: ReplayBuffer | None = None
        self._replay_rng = np.random.default_rng(None if seed is None else [seed, 1])

    def _setup_model(self) -> None:
        super()._setup_model()  # type: ignore[misc]
        if self.actor_update == "episode_replay" and self._actor_replay is None:
            obs_shape = (int(np.prod(self.observation_space.shape)),)
            act_shape = (int(np.prod(self.action_space.shape)),)
            fields = {"obs": (obs_shape, np.float32), "actions": (act_shape, np.float32), "advantages": ((), np.float64)}
            self._actor_replay = ReplayBuffer(self.replay_buffer_size, fields)

    def set_random_seed(self, seed: int | None = None) -> None:
        """
        Seed python, numpy, torch, the action space, the env, the exploration noise and the replay draws.

        :param seed: the seed; None leaves the generators as they are
        """
        super().set_random_seed(seed)  # type: ignore[misc]
        if seed is not None:
            self._replay_rng = np.random.default_rng([seed, 1])

    def _actor_rule(self, obs: np.ndarray, actions: np.ndarray, advantages: np.ndarray, stds: np.ndarray) -> list[np.ndarray]:
        # CACLA: where delta > 0, move mu(S) toward the action that did better than expected
        if self._actor_replay is not None:  # learned from at the episode end
            self._actor_replay.add(obs=obs.reshape(len(obs), -1), actions=actions, advantages=advantages)
            return []
        if not self.variance_scaled:
            return [cacla_weights(advantages)]
        repeats, self._delta_variance = variance_scaled_repeats(advantages, self._delta_variance)
        return [(repeats > r).astype(np.float64) for r in range(int(repeats.max(initial=0)))]

    def _fused_actor_rule(self) -> str | None:
        # the compiled step has the plain rule only
        return None if self._actor_replay is not None or self.variance_scaled else "cacla"

    def _on_episode_end(self, env_index: int) -> None:
        # the authors' variant: minibatch steps on MSE(mu(S), A) over replayed samples with delta > 0
        if self._actor_replay is None:
            return
        for _ in range(self.replay_gradient_steps):
            batch = self._actor_replay.sample(self._replay_rng, self.replay_batch_size)
            positive = None if batch is None else batch["advantages"] > 0.0
            if positive is not None and positive.any():
                self._clipped_actor_step(batch["obs"][positive], batch["actions"][positive])

    def _clipped_actor_step(self, obs: np.ndarray, actions: np.ndarray) -> None:
        """
        One autograd actor step on MSE(mu(S), A) (the mean over samples and action dimensions), its
        gradient norm clipped to ``replay_max_grad_norm``.

        :param obs: raw observations, shape (m, obs_dim)
        :param actions: the actions to move toward, shape (m, act_dim)
        """
        policy = self.policy
        features = policy.scale_observation(th.as_tensor(obs, device=self.device))
        targets = th.as_tensor(actions, device=self.device, dtype=th.float32).reshape(len(actions), -1)
        actor_loss = th.nn.functional.mse_loss(policy.actor_mean(features), targets)
        actor_loss_value = float(actor_loss.detach())
        self._check_finite(math.isfinite(actor_loss_value), "actor", "its loss is", actor_loss_value)  # type: ignore[attr-defined]
        policy.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        th.nn.utils.clip_grad_norm_(policy.actor.parameters(), self.replay_max_grad_norm)
        policy.actor_optimizer.step()
        assert self._learner is not None
        self._learner.weights_changed()
        self._count_actor_step(actor_loss_value)  # type: ignore[attr-defined]


class CACLA(CaclaActor, OnlineActorCritic):
    """
    CACLA, the Continuous Actor-Critic Learning Automation (van Hasselt and Wiering, 2007).

    Same TD(0) critic as :class:`~sb3_tocla.AC`; the actor moves toward the action taken only when
    it turned out better than expected: if delta_t > 0, one step on 0.5 ||mu(S_t) - A_t||^2 (the size
    of delta_t does not matter, unless ``variance_scaled``).

    :param policy: the policy model to use (``"MlpPolicy"`` or a policy class)
    :param env: the environment to learn from (if registered in Gym, can be str)
    :param actor_learning_rate: step size of the actor (Adam, or ObGD with the recipe), a float or a schedule of the
        remaining progress (None: the recipe's; without one the paper's Table III value)
    :param critic_learning_rate: step size of the critic (None: the recipe's; without one Table III's)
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
    :param exploration_std: initial standard deviation sigma of the Gaussian exploration noise (None:
        the recipe's; the paper's 1.0)
    :param exploration_decay: per finished episode (or step, see ``exploration_decay_per``),
        sigma <- max(exploration_std_min, sigma * decay) (None: the recipe's; the paper's 0.9995)
    :param exploration_std_min: the floor of sigma (None: the recipe's; the paper's 0.1)
    :param normalize_observations: True or ``"bounds"``: scale each observation dimension with real
        bounds (finite and within +-1e6; larger ones stand for "unbounded") to [-1, 1]; ``"running"``:
        by running mean and variance (``VecNormalize``'s arithmetic, saved with the model); False or
        ``"none"``: as they are (None: the recipe's; the paper's True)
    :param bootstrap_time_limits: at a time-limit truncation, treat the end as terminal, V = 0 (False,
        the default: as the paper's authors' code did, and what learns best on MountainCarContinuous-v0,
        docs/reproduction.md), or bootstrap the critic's target from V(S_T) (True: SB3's convention,
        right where the time limit is not part of the task)
    :param exploration_decay_per: ``"episode"`` or ``"step"``: when sigma decays (None: the recipe's;
        the paper's ``"episode"``)
    :param scale_rewards: scale rewards by the running standard deviation of the discounted return
        (``VecNormalize(norm_reward=True)``'s arithmetic, kept with the model) (None: the recipe's;
        the paper's False)
    :param recipe: None, the paper's settings, or ``"streaming"``, the streaming recipe
        (docs/streaming.md): every argument left at None, and every policy setting ``policy_kwargs``
        does not give, takes the recipe's value
    :param stats_window_size: window size for the rollout logging, in episodes
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments passed to the policy on creation
    :param verbose: verbosity level: 0 no output, 1 info messages, 2 debug messages
    :param seed: seed for the pseudo random generators
    :param device: device (cpu, cuda, ...) on which the code should be run
    :param _init_setup_model: whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    # the paper's values (Table III) of the arguments left at None without a recipe
    _paper_defaults: ClassVar[dict[str, Any]] = dict(
        actor_learning_rate=4.333557417e-3,
        critic_learning_rate=7.373596187e-4,
    )

    def __init__(
        self,
        policy: str | type[OnlineActorCriticPolicy] = "MlpPolicy",
        env: GymEnv | str | None = None,
        actor_learning_rate: float | Schedule | None = None,
        critic_learning_rate: float | Schedule | None = None,
        gamma: float = 0.99,
        variance_scaled: bool = False,
        actor_update: str = "online",
        critic_update: str = "online",
        replay_buffer_size: int = 4000,
        replay_gradient_steps: int = 100,
        replay_batch_size: int = 32,
        replay_max_grad_norm: float = 1.0,
        exploration_std: float | None = None,
        exploration_decay: float | None = None,
        exploration_std_min: float | None = None,
        normalize_observations: bool | str | None = None,
        bootstrap_time_limits: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
        exploration_decay_per: str | None = None,
        scale_rewards: bool | None = None,
        recipe: str | None = None,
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
            exploration_decay_per=exploration_decay_per,
            scale_rewards=scale_rewards,
            recipe=recipe,
        )
        if critic_update not in CRITIC_UPDATES:
            raise ValueError(f"critic_update must be one of {CRITIC_UPDATES}, got {critic_update!r}")
        self._set_cacla_actor(
            variance_scaled,
            actor_update,
            replay_buffer_size,
            replay_gradient_steps,
            replay_batch_size,
            replay_max_grad_norm,
            seed,
        )
        self.critic_update = critic_update
        self._critic_replay: ReplayBuffer | None = None
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        if self.critic_update == "episode_replay" and self._critic_replay is None:
            obs_shape = (int(np.prod(self.observation_space.shape)),)
            fields = {
                "obs": (obs_shape, np.float32),
                "rewards": ((), np.float64),
                "next_obs": (obs_shape, np.float32),
                "terminals": ((), bool),
            }
            self._critic_replay = ReplayBuffer(self.replay_buffer_size, fields)

    def _make_return_estimator(self) -> OneStepReturn:
        # critic target: R_{t+1} + gamma V(S_{t+1})
        return OneStepReturn(self.gamma)

    @property
    def _critic_learns_online(self) -> bool:  # type: ignore[override]
        return self.critic_update == "online"

    def _observe_transitions(
        self, obs: np.ndarray, rewards: list[float], next_obs: np.ndarray, terminated: list[bool]
    ) -> None:
        if self._critic_replay is not None:
            self._critic_replay.add(obs=obs, rewards=rewards, next_obs=next_obs, terminals=terminated)

    def _on_episode_end(self, env_index: int) -> None:
        # the authors' variant: the critic's minibatch steps on replayed transitions, then the actor's
        if self._critic_replay is not None:
            for _ in range(self.replay_gradient_steps):
                batch = self._critic_replay.sample(self._replay_rng, self.replay_batch_size)
                if batch is not None:
                    self._critic_replay_step(batch["obs"], batch["rewards"], batch["next_obs"], batch["terminals"])
        super()._on_episode_end(env_index)

    def _critic_replay_step(self, obs: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray, terminals: np.ndarray) -> None:
        """
        One autograd critic step on MSE(V(S), R + gamma V(S')) over replayed transitions, the target
        held fixed (V(S') = 0 where terminal).

        :param obs: raw observations S, shape (m, obs_dim)
        :param rewards: the rewards R, shape (m,)
        :param next_obs: raw observations S', shape (m, obs_dim)
        :param terminals: whether V(S') counts as 0, shape (m,)
        """
        policy = self.policy
        with th.no_grad():
            next_values = policy.value(policy.scale_observation(th.as_tensor(next_obs, device=self.device)))
            not_terminal = th.as_tensor(~terminals, device=self.device, dtype=th.float32)
            targets = th.as_tensor(rewards, device=self.device, dtype=th.float32) + self.gamma * not_terminal * next_values
        values = policy.value(policy.scale_observation(th.as_tensor(obs, device=self.device)))
        critic_loss = th.nn.functional.mse_loss(values, targets)
        critic_loss_value = float(critic_loss.detach())
        self._check_finite(math.isfinite(critic_loss_value), "critic", "its replay loss is", critic_loss_value)
        policy.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        policy.critic_optimizer.step()
        assert self._learner is not None
        self._learner.weights_changed()
