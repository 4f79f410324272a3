"""The online one-step actor-critic loop shared by AC, CACLA, FAC and TOCLA.

Every environment step: act with mu(S) + N(0, sigma^2), step the env, compute V(S') once, feed each
env's return estimator (TD(0) or the K-bounded lambda-return), and for the states whose target
became ready take one critic step on 0.5 (target - V(S))^2 and the actor steps of the algorithm's
actor rule. The networks' computations are a learner's (:mod:`sb3_tocla.common.learners`); an
algorithm says which return estimator its critic uses (:meth:`OnlineActorCritic._make_return_estimator`)
and the weights of its actor steps (:meth:`OnlineActorCritic._actor_rule`).
"""

from __future__ import annotations

from collections import deque
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule
from stable_baselines3.common.vec_env import VecEnv

from sb3_tocla.common.algorithm import AlgorithmDefinition
from sb3_tocla.common.arguments import check_no_double_normalization, check_policy, loop_arguments
from sb3_tocla.common.checks import (
    check_spaces,
)
from sb3_tocla.common.learner_choice import make_learner
from sb3_tocla.common.learners import DivergenceError, Learner, ObGDLearner, flush_denormals
from sb3_tocla.common.live import LiveSession
from sb3_tocla.common.normalization import ReturnScaler
from sb3_tocla.common.policies import MAX_SCALED_BOUND, OnlineActorCriticPolicy
from sb3_tocla.common.python_step import PythonStep
from sb3_tocla.common.recipes import recipe_settings
from sb3_tocla.common.saving import Saving
from sb3_tocla.common.step_shell import StepShell
from sb3_tocla.common.step_state import ReturnEstimator, StepState, refuse_env_output
from sb3_tocla.common.train_log import TrainLogging, TrainStats

__all__ = ["DivergenceError", "OnlineActorCritic", "ReturnEstimator", "flush_denormals"]

SelfOnlineActorCritic = TypeVar("SelfOnlineActorCritic", bound="OnlineActorCritic")


class OnlineActorCritic(AlgorithmDefinition, StepShell, TrainLogging, Saving):
    """
    Base class of the online actor-critic algorithms, with no rollout or replay buffer.

    Each environment step updates the critic on every state whose target became ready and the actor
    by the algorithm's rule: one state per env for TD(0), and for Forward TD(lambda) none during the
    first K - 1 steps of an episode, then one, and at an episode end every state still waiting, one
    optimiser step after the other. The states of several envs are updated together, as the mean.

    :param policy: the policy model to use (``"MlpPolicy"`` or a policy class)
    :param env: the environment to learn from (if registered in Gym, can be str)
    :param actor_learning_rate: step size of the actor's optimiser, a float or a schedule of the
        remaining progress (from 1 to 0) (None: the recipe's, or the algorithm's paper value)
    :param critic_learning_rate: step size of the critic's optimiser, a float or a schedule (None: as above)
    :param gamma: discount factor, in [0, 1]
    :param exploration_std: initial standard deviation sigma of the Gaussian exploration noise
    :param exploration_decay: after every finished episode of an env (or every step, see
        ``exploration_decay_per``), that env's sigma becomes ``max(exploration_std_min, sigma *
        exploration_decay)``; in (0, 1]
    :param exploration_std_min: the floor of sigma
    :param exploration_decay_per: ``"episode"`` (the paper's schedule) or ``"step"``: when sigma decays
    :param normalize_observations: True or ``"bounds"``: scale each observation dimension with real
        bounds (finite and within +-1e6; larger ones stand for "unbounded") to [-1, 1]; ``"running"``:
        normalise by running mean and variance, updated with every observation during ``learn()``
        (``VecNormalize``'s arithmetic, saved with the model); False or ``"none"``: leave them as they
        are (for a ``VecNormalize`` that already normalises them)
    :param scale_rewards: divide rewards by the running standard deviation of the discounted return
        (``VecNormalize(norm_reward=True)``'s arithmetic, kept with the model); the return estimators
        and the critic see the scaled rewards, the episode statistics the env's own
    :param bootstrap_time_limits: at a time-limit truncation, treat the end as terminal, V = 0 (False,
        the default: as the paper's authors' code did, and what learns best on MountainCarContinuous-v0,
        docs/reproduction.md, and level or better with the streaming recipe and a time feature on the
        nine-task benchmark), or bootstrap the critic's target from V(S_T) (True: SB3's convention,
        right where the time limit is not part of the task, and better on most of the nine tasks with
        the recipe and no time feature; docs/online_loop.md)
    :param recipe: None (the paper's settings) or ``"streaming"`` (docs/streaming.md): the arguments
        left at None take the recipe's values, and ``policy_kwargs`` is merged over the recipe's
        policy settings
    :param stats_window_size: window size for the rollout logging, in episodes
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments passed to the policy on creation
        (``net_arch``, ``activation_fn``, ``optimizer_class``, ``optimizer_kwargs``)
    :param verbose: verbosity level: 0 no output, 1 info messages, 2 debug messages
    :param seed: seed for the pseudo random generators (networks, exploration noise, env)
    :param device: device (cpu, cuda, ...) on which the code should be run
    :param _init_setup_model: whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": OnlineActorCriticPolicy}
    policy: OnlineActorCriticPolicy

    def __init__(
        self,
        policy: str | type[OnlineActorCriticPolicy],
        env: GymEnv | str | None,
        actor_learning_rate: float | Schedule | None = None,
        critic_learning_rate: float | Schedule | None = None,
        gamma: float = 0.99,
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
        # the arguments left at None take the recipe's values (the paper's without one); checked before the env is made
        self.recipe = recipe
        self._settings = recipe_settings(recipe, self._paper_defaults)
        check_policy(type(self).__name__, policy, self.policy_aliases)
        arguments = loop_arguments(
            self._settings,
            recipe,
            self._actor_learns_from == "sampled",
            dict(
                actor_learning_rate=actor_learning_rate,
                critic_learning_rate=critic_learning_rate,
                gamma=gamma,
                exploration_std=exploration_std,
                exploration_decay=exploration_decay,
                exploration_std_min=exploration_std_min,
                exploration_decay_per=exploration_decay_per,
                normalize_observations=normalize_observations,
                scale_rewards=scale_rewards,
                bootstrap_time_limits=bootstrap_time_limits,
                stats_window_size=stats_window_size,
                verbose=verbose,
                seed=seed,
                tensorboard_log=tensorboard_log,
                policy_kwargs=policy_kwargs,
            ),
        )
        actor_learning_rate, critic_learning_rate = arguments["actor_learning_rate"], arguments["critic_learning_rate"]
        #: what the step engines count for the logs (before SB3's constructor, which sets ``_n_updates``)
        self._train_stats = TrainStats()
        super().__init__(
            policy=policy,
            env=env,
            learning_rate=actor_learning_rate,
            policy_kwargs=arguments["policy_kwargs"],
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            support_multi_env=True,
            seed=seed,
        )

        self.actor_learning_rate = actor_learning_rate
        self.critic_learning_rate = critic_learning_rate
        self.gamma = gamma
        self.exploration_std = arguments["exploration_std"]
        self.exploration_decay = arguments["exploration_decay"]
        self.exploration_std_min = arguments["exploration_std_min"]
        self.normalize_observations = arguments["normalize_observations"]
        self.exploration_decay_per = arguments["exploration_decay_per"]
        self.scale_rewards = bool(arguments["scale_rewards"])
        self.bootstrap_time_limits = bool(bootstrap_time_limits)  # a numpy bool as a plain one
        #: the running statistics of the discounted return (``scale_rewards``); saved with the model
        self._reward_scaler: ReturnScaler | None = None

        # Per-env learning state, created at the first learn(); saved with the model.
        self.exploration_stds: np.ndarray | None = None
        self._return_estimators: list[ReturnEstimator] | None = None
        self._pending: list[deque] | None = None
        self._noise_rng = np.random.default_rng(seed)
        self._learner: Learner | None = None  # chosen by learn(): autograd or the compiled kernels
        self._step_state: StepState | None = None  # what the engine works on, made by learn()
        # the engine of the step's computing during a learn(): PythonStep, or the compiled FusedStep where it applies
        self._engine: Any = None
        self._live_session: LiveSession | None = None  # the open live session, if any (live())
        # saved with the model, so that load() can refuse another algorithm's file
        self._algorithm_name = type(self).__name__

        if _init_setup_model:
            self._setup_model()

    # ---- model set-up ------------------------------------------------------------------------------

    def _setup_model(self) -> None:
        self.actor_lr_schedule = FloatSchedule(self.actor_learning_rate)
        self.critic_lr_schedule = FloatSchedule(self.critic_learning_rate)
        self.lr_schedule = self.actor_lr_schedule
        # Seeds torch (network init) and the env; the exploration noise generator keeps its state,
        # so that a loaded model goes on with the noise it would have drawn.
        super().set_random_seed(self.seed)
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space,
            self.action_space,
            self.actor_lr_schedule,
            self.critic_lr_schedule,
            normalize_observations=self.normalize_observations,
            exploration_std=self.exploration_std,
            **self.policy_kwargs,
        )
        self.policy = self.policy.to(self.device)
        if self.policy.learn_std and self._actor_learns_from != "sampled":
            raise ValueError(
                f"policy_kwargs learn_std=True needs a policy-gradient actor (AC, FAC, StreamAC): {type(self).__name__}'s "
                "actor rule has no gradient for sigma; schedule it with exploration_std and exploration_decay instead"
            )
        if self.policy.unscaled_dimensions and self.verbose >= 1:
            print(
                f"{type(self).__name__}: observation dimensions {self.policy.unscaled_dimensions} are not scaled: "
                f"their bounds are infinite or beyond +-{MAX_SCALED_BOUND:g}"
            )
        if self.exploration_stds is not None:
            self.policy.exploration_std = float(self.exploration_stds[0])

    @classmethod
    def _wrap_env(cls, env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:  # type: ignore[override]
        """
        SB3's wrapping of an env (``Monitor``, ``DummyVecEnv``), then :func:`check_spaces`: an env the
        algorithms cannot learn is refused here, before SB3's own checks give advice that does not apply
        (``MultiInputPolicy`` for a Dict observation space).

        :param env: the env
        :param verbose: verbosity level
        :param monitor_wrapper: whether to wrap a gymnasium env in a ``Monitor``
        :return: the vectorised env
        """
        vec_env = BaseAlgorithm._wrap_env(env, verbose, monitor_wrapper)
        check_spaces(cls.__name__, vec_env.observation_space, vec_env.action_space)
        return vec_env

    def set_random_seed(self, seed: int | None = None) -> None:
        """
        Seed python, numpy, torch, the action space, the env and the exploration noise.

        :param seed: the seed; None leaves the generators as they are
        """
        super().set_random_seed(seed)
        if seed is not None:
            self._noise_rng = np.random.default_rng(seed)

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        env_resets = reset_num_timesteps or self._last_obs is None
        total_timesteps, callback = super()._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        if self.exploration_stds is None:
            self.exploration_stds = np.full(self.n_envs, float(self.exploration_std))
        elif len(self.exploration_stds) != self.n_envs:
            self.exploration_stds = np.resize(self.exploration_stds, self.n_envs)
        if env_resets or self._return_estimators is None or len(self._return_estimators) != self.n_envs:
            self._return_estimators = [self._make_return_estimator() for _ in range(self.n_envs)]
            self._pending = [deque() for _ in range(self.n_envs)]
        if isinstance(self._last_obs, np.ndarray) and not np.isfinite(self._last_obs).all():
            refuse_env_output(self.env, self._last_obs, np.zeros(self.n_envs), self.num_timesteps, "first observation")
        check_no_double_normalization(self._vec_normalize_env, self.policy.observation_normalization, self.scale_rewards)
        running_statistics = self.policy.observation_normalization == "running"
        if running_statistics and env_resets:
            self.policy.update_observation_statistics(self._last_obs)  # as VecNormalize does at a reset
        if self.scale_rewards:
            if self._reward_scaler is None:
                self._reward_scaler = ReturnScaler(self.n_envs, self.gamma)
            if env_resets or len(self._reward_scaler.returns) != self.n_envs:
                self._reward_scaler.reset(self.n_envs)
        # constant learning rates are set once here, not at every step
        self._scheduled_learning_rates = callable(self.actor_learning_rate) or callable(self.critic_learning_rate)
        # chosen again at every learn(): a load or set_parameters replaces the tensors it works on
        self._learner, reason = make_learner(self.policy, self._trace_decay)
        if reason is not None and self.policy.fast_updates and self.verbose >= 1:
            print(f"{type(self).__name__}: training with autograd, the compiled updates do not apply ({reason})")
        self._set_learning_rates()
        self._step_state = StepState(
            learner=self._learner,
            estimators=self._return_estimators,
            pending=self._pending,  # type: ignore[arg-type]
            stds=self.exploration_stds,
            noise_rng=self._noise_rng,
            action_low=self.action_space.low.astype(np.float32).ravel(),
            action_high=self.action_space.high.astype(np.float32).ravel(),
            running_statistics=running_statistics,
            reward_scaler=self._reward_scaler if self.scale_rewards else None,
            stats=self._train_stats,
            learns_from=self._actor_learns_from,
            compiled_rule=self._fused_actor_rule(),
            critic_learns_online=self._critic_learns_online,
            entropy_coef=float(self.entropy_coef),
            gamma=float(self.gamma),
            update_actor=self._update_actor,
            observe_transitions=self._observe_transitions,
        )
        self._engine = PythonStep(self._step_state)
        if self.use_fused_step and isinstance(self._learner, ObGDLearner):
            # imported here, as the compiled ObGD learner is (numba kernels)
            from sb3_tocla.common.fused_step import FusedStep, fused_unsupported_reason

            if fused_unsupported_reason(self._step_state) is None:
                self._engine = FusedStep(self._step_state)
        return total_timesteps, callback

    def _set_learning_rates(self) -> None:
        assert self._learner is not None
        progress = self._current_progress_remaining
        self._learner.set_learning_rates(self.actor_lr_schedule(progress), self.critic_lr_schedule(progress))

    # ---- the loop ----------------------------------------------------------------------------------

    def learn(
        self: SelfOnlineActorCritic,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfOnlineActorCritic:
        """
        Learn online for ``total_timesteps`` environment steps (summed over envs).

        :param total_timesteps: the number of environment steps to train on
        :param callback: callback(s) called at every step with the state of the algorithm
        :param log_interval: dump the logs every ``log_interval`` finished episodes (None: never)
        :param tb_log_name: the name of the run for tensorboard (default: the algorithm's name)
        :param reset_num_timesteps: whether to reset the step counter and start new episodes
        :param progress_bar: display a progress bar using tqdm and rich
        :return: the trained model
        """
        if self._live_session is not None:
            raise RuntimeError(f"{type(self).__name__} has a live session open: close it before learn()")
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name or type(self).__name__, progress_bar
        )
        callback.on_training_start(locals(), globals())
        assert self.env is not None
        try:
            with flush_denormals():
                while self.num_timesteps < total_timesteps:
                    callback.on_rollout_start()
                    if not self._online_step(callback, log_interval):
                        break
                    callback.on_rollout_end()
        finally:
            if self._engine is not None:  # the compiled step's state, written back to the model's Python objects
                self._engine.sync()
                self._engine = None
        callback.on_training_end()
        return self

    def live(
        self,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int | None = 4,
        tb_log_name: str = "",
        reset_num_timesteps: bool = True,
    ) -> LiveSession:
        """
        A live session: learning inside a loop the caller owns, by ``act()`` and ``observe()`` calls
        (:class:`~sb3_tocla.common.live.LiveSession`, docs/live.md), with the same numbers as ``learn()``.

        :param total_timesteps: the steps the session plans, for the learning-rate schedules (None: no end)
        :param callback: callback(s) called at every step (a False stops the session)
        :param log_interval: dump the logs every ``log_interval`` finished episodes (None: never)
        :param tb_log_name: the name of the run for tensorboard (default: the algorithm's name)
        :param reset_num_timesteps: start the step counter anew (False: go on from the last learn() or session)
        :return: the session (a context manager, which closes it)
        """
        return LiveSession(self, total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps)

    def _online_step(self, callback: BaseCallback, log_interval: int | None) -> bool:
        """
        One environment step of every env, and the updates it makes ready. False: stop training.

        The step's computing is the engine's (:class:`~sb3_tocla.common.python_step.PythonStep`, or
        the compiled :class:`~sb3_tocla.common.fused_step.FusedStep` where it applies): its ``act``
        before the env's step (:meth:`_act_step`), its ``learn`` after it (:meth:`_learn_step`); a
        live session (:mod:`sb3_tocla.common.live`) calls the same two halves around the user's own step.
        """
        assert self.env is not None
        obs = self._last_obs
        assert isinstance(obs, np.ndarray)
        actions, learned_actions = self._act_step(obs)
        new_obs, rewards, dones, infos = self.env.step(actions.reshape((self.n_envs, *self.action_space.shape)))
        return self._learn_step(obs, actions, learned_actions, new_obs, rewards, dones, infos, callback, log_interval)
