"""The online one-step actor-critic loop shared by AC, CACLA, FAC and TOCLA.

Every environment step: act with mu(S) + N(0, sigma^2), step the env, compute V(S') once, feed each
env's return estimator (TD(0) or the K-bounded lambda-return), and for the states whose target
became ready take one critic step on 0.5 (target - V(S))^2 and the actor steps of the algorithm's
actor rule. The networks' computations are a learner's (:mod:`sb3_tocla.common.learners`); an
algorithm says which return estimator its critic uses (:meth:`OnlineActorCritic._make_return_estimator`)
and the weights of its actor steps (:meth:`OnlineActorCritic._actor_rule`).
"""

from __future__ import annotations

import contextlib
import io
import math
import pathlib
from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from typing import Any, ClassVar, Protocol, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule
from stable_baselines3.common.vec_env import VecEnv

from sb3_tocla.common.arguments import check_policy, loop_arguments
from sb3_tocla.common.checks import (
    check_learning_rate,
    check_saved_by,
    check_spaces,
)
from sb3_tocla.common.learner_choice import make_learner
from sb3_tocla.common.learners import DivergenceError, Learner, ObGDLearner
from sb3_tocla.common.normalization import ReturnScaler
from sb3_tocla.common.policies import MAX_SCALED_BOUND, OnlineActorCriticPolicy
from sb3_tocla.common.recipes import recipe_settings
from sb3_tocla.common.train_log import TrainLogging

__all__ = ["DivergenceError", "OnlineActorCritic", "ReturnEstimator"]

SelfOnlineActorCritic = TypeVar("SelfOnlineActorCritic", bound="OnlineActorCritic")


class ReturnEstimator(Protocol):
    """What the loop needs of a critic target: see :mod:`sb3_tocla.common.lambda_return`."""

    horizon: int

    def reset(self) -> None: ...

    def step(self, reward: float, next_value: float, terminated: bool, truncated: bool) -> list[tuple[int, float]]: ...


def _both_learning_rates(name: str, overrides: dict[str, Any] | None) -> dict[str, Any]:
    """
    ``overrides`` (load's ``custom_objects`` or keyword arguments) with SB3's one ``learning_rate``
    given to both networks, where their own names do not give them a rate.

    :param name: which argument ``overrides`` is, for the message
    :param overrides: the attributes to replace, by name
    :return: a new dict
    """
    overrides = dict(overrides or {})
    # 0 too: SB3's rate of a model loaded only to act (the Zoo's enjoy)
    if "learning_rate" in overrides:
        check_learning_rate(f"{name}['learning_rate']", overrides["learning_rate"], zero=True)
        for own in ("actor_learning_rate", "critic_learning_rate"):
            overrides.setdefault(own, overrides["learning_rate"])
    for own in ("actor_learning_rate", "critic_learning_rate"):
        if own in overrides:
            check_learning_rate(f"{name}[{own!r}]", overrides[own], zero=True)
    return overrides


@contextlib.contextmanager
def flush_denormals() -> Iterator[None]:
    """
    Treat subnormal floats as zero inside the block, and restore the previous mode after it.

    With batch-1 updates many gradient entries are exactly zero, Adam's moments then decay into the
    subnormal range, and CPU arithmetic on subnormals is several times slower.
    """
    # torch has no getter for the mode: a subnormal times one is zero only when it is on
    previous = th.tensor([1e-39]).mul(1.0).item() == 0.0
    th.set_flush_denormal(True)
    try:
        yield
    finally:
        th.set_flush_denormal(previous)


class OnlineActorCritic(TrainLogging, BaseAlgorithm):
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
    #: whether ``train/actor_update_fraction`` is logged (the CACLA rule updates only when delta > 0)
    _logs_update_fraction: ClassVar[bool] = False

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
        self._n_actor_updates = 0
        self._learner: Learner | None = None  # chosen by learn(): autograd or the compiled kernels
        self._fused: Any = None  # the compiled step (fused_step.FusedStep), during a learn() it applies to
        # saved with the model, so that load() can refuse another algorithm's file
        self._algorithm_name = type(self).__name__
        self._reset_train_stats()

        if _init_setup_model:
            self._setup_model()

    # ---- what an algorithm defines -----------------------------------------------------------------

    #: the algorithm's own paper values of the arguments left at None (Table III's learning rates, lambda)
    _paper_defaults: ClassVar[dict[str, Any]] = {}

    def _setting(self, name: str, value: Any) -> Any:
        """The value of argument ``name``: ``value``, or the recipe's where it is None."""
        return self._settings[name] if value is None else value

    def _make_return_estimator(self) -> ReturnEstimator:
        """The critic target of one env: TD(0) or the K-bounded lambda-return."""
        raise NotImplementedError

    def _actor_rule(
        self, obs: np.ndarray, actions: np.ndarray, advantages: np.ndarray, stds: np.ndarray
    ) -> Sequence[np.ndarray]:
        """
        The actor rule: the actor steps to take on samples whose advantage is known.

        Each step is one optimiser step on mean_i w_i 0.5 ||mu(S_i) - A_i||^2 with the weights it is
        given (see :mod:`sb3_tocla.common.actor_rules`); the loop takes them in order.

        :param obs: raw observations of the states S, shape (m, obs_dim)
        :param actions: actions A taken in S (see ``_actor_learns_from``), shape (m, act_dim)
        :param advantages: target - V(S), computed before the critic step, shape (m,)
        :param stds: the exploration sigma under which each A was drawn, shape (m,)
        :return: one weight array of shape (m,) per actor step, none for no step
        """
        raise NotImplementedError

    #: the action the actor rule learns from: ``"executed"``, clip(A, low, high) as the env received
    #: it (the CACLA rule moves toward it), or ``"sampled"``, A = mu(S) + N(0, sigma^2) itself (the
    #: policy gradient's score)
    _actor_learns_from: ClassVar[str] = "executed"

    #: whether the critic steps toward each target when it is ready (False: it learns some other
    #: way, such as CACLA's episode-end replay, and the targets only give the advantages)
    _critic_learns_online: bool = True

    def _update_actor(
        self, obs: np.ndarray, actions: np.ndarray, advantages: np.ndarray, stds: np.ndarray, rows: np.ndarray | None
    ) -> None:
        """
        The actor's update on a round of ready samples: the steps of :meth:`_actor_rule`, in order
        (the policy-gradient algorithms take their score step instead).

        :param obs: raw observations, shape (m, obs_dim)
        :param actions: the actions (see ``_actor_learns_from``), shape (m, act_dim)
        :param advantages: target - V(S), shape (m,)
        :param stds: the scheduled sigma of each sample, shape (m,)
        :param rows: where these states are in this step's actor pass, or None
        """
        for weights in self._actor_rule(obs, actions, advantages, stds):
            if self._actor_step(obs, actions, weights, rows):
                rows = None  # the weights moved: the kept pass is stale

    #: the decay gamma * lambda of the learner's eligibility traces (0: none; StreamAC's are on)
    _trace_decay: float = 0.0

    def _fused_actor_rule(self) -> str | None:
        """
        The actor rule's name for the compiled step (:mod:`sb3_tocla.common.fused_step`): ``"cacla"``
        (a step toward A where delta > 0) or ``"score"`` (the policy-gradient score step), or None
        where the rule has no compiled step (the Python loop then does every step).
        """
        return None

    #: whether learn() may use the compiled step where it applies (False: always the Python loop)
    use_fused_step: bool = True

    def _observe_transitions(
        self, obs: np.ndarray, rewards: list[float], next_obs: np.ndarray, terminated: list[bool]
    ) -> None:
        """
        Called with every step's transitions, before any update (for an algorithm that keeps them).

        :param obs: raw observations S, shape (n_envs, obs_dim)
        :param rewards: R of each env
        :param next_obs: S' (the terminal observation where a time limit's end is bootstrapped)
        :param terminated: whether V(S') counts as 0, per env
        """

    def _on_episode_end(self, env_index: int) -> None:
        """
        Called when an episode of env ``env_index`` has ended, after its last updates.

        :param env_index: the env whose episode ended
        """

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

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.actor_optimizer", "policy.critic_optimizer"], []

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfOnlineActorCritic],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfOnlineActorCritic:
        """
        Load a model saved by this algorithm; a file saved by another algorithm is refused, naming it.

        :param path: the zip file (or a file-like object)
        :param env: the environment to run the loaded model on (None: only predict)
        :param device: the device of the model
        :param custom_objects: objects to use instead of those in the file, by name; ``learning_rate``
            (SB3's one rate) sets both ``actor_learning_rate`` and ``critic_learning_rate``, except one
            given by its own name
        :param print_system_info: print the system info of the file and of this machine
        :param force_reset: reset the environment before the next ``learn()``
        :param kwargs: attributes to change when loading (``learning_rate`` as in ``custom_objects``)
        :return: the model, its optimisers at the (new) learning rates
        """
        check_saved_by(path, cls.__name__)
        custom_objects = _both_learning_rates("custom_objects", custom_objects)
        kwargs = _both_learning_rates("kwargs", kwargs)
        model = super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        # the optimisers' states came from the file with its rates: those of the schedules now apply
        progress = model._current_progress_remaining
        for optimizer, schedule in (
            (model.policy.actor_optimizer, model.actor_lr_schedule),
            (model.policy.critic_optimizer, model.critic_lr_schedule),
        ):
            for group in optimizer.param_groups:
                group["lr"] = schedule(progress)
        return model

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
            self._refuse_env_output(self._last_obs, np.zeros(self.n_envs), "first observation")
        self._check_no_double_normalization()
        self._running_statistics = self.policy.observation_normalization == "running"
        if self._running_statistics and env_resets:
            self.policy.update_observation_statistics(self._last_obs)  # as VecNormalize does at a reset
        if self.scale_rewards:
            if self._reward_scaler is None:
                self._reward_scaler = ReturnScaler(self.n_envs, self.gamma)
            if env_resets or len(self._reward_scaler.returns) != self.n_envs:
                self._reward_scaler.reset(self.n_envs)
        self._stds_column = self.exploration_stds.astype(np.float32)[:, None]
        self._env_rows = np.arange(self.n_envs)
        self._critic_rows = self._env_rows + self.n_envs
        # constant learning rates are set once here, not at every step
        self._scheduled_learning_rates = callable(self.actor_learning_rate) or callable(self.critic_learning_rate)
        self._action_low = self.action_space.low.astype(np.float32).ravel()
        self._action_high = self.action_space.high.astype(np.float32).ravel()
        # chosen again at every learn(): a load or set_parameters replaces the tensors it works on
        self._learner, reason = make_learner(self.policy, self._trace_decay)
        if reason is not None and self.policy.fast_updates and self.verbose >= 1:
            print(f"{type(self).__name__}: training with autograd, the compiled updates do not apply ({reason})")
        self._set_learning_rates()
        self._fused = None
        if self.use_fused_step and isinstance(self._learner, ObGDLearner):
            # imported here, as the compiled ObGD learner is (numba kernels)
            from sb3_tocla.common.fused_step import FusedStep, fused_unsupported_reason

            if fused_unsupported_reason(self) is None:
                self._fused = FusedStep(self)
        return total_timesteps, callback

    def _check_no_double_normalization(self) -> None:
        # a VecNormalize under a model that normalises by itself would normalise twice
        vec_normalize = self._vec_normalize_env
        if vec_normalize is None:
            return
        if self.policy.observation_normalization == "running" and vec_normalize.norm_obs:
            raise ValueError(
                "normalize_observations='running' normalises observations itself, and the env is a VecNormalize that "
                "normalises them too: use one (VecNormalize(norm_obs=False) or normalize_observations=False)"
            )
        if self.scale_rewards and vec_normalize.norm_reward:
            raise ValueError(
                "scale_rewards=True scales rewards itself, and the env is a VecNormalize that scales them too: use one "
                "(VecNormalize(norm_reward=False) or scale_rewards=False)"
            )

    def _excluded_save_params(self) -> list[str]:
        # the learner holds (views of) the policy's tensors: made again by learn()
        return [*super()._excluded_save_params(), "_learner", "_settings", "_fused", "_acted_passes"]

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
            self._end_fused_step()
        callback.on_training_end()
        return self

    def _end_fused_step(self) -> None:
        """Write the compiled step's state back to the model's Python objects, and drop it."""
        if self._fused is not None:
            self._fused.write_back()
            self._fused = None

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """
        Save the model (during ``learn()`` too, with the compiled step's state written back first).

        :param path: the file (or a file-like object)
        :param exclude: names of parameters to leave out, in addition to the defaults
        :param include: names of parameters to save that would otherwise be left out
        """
        if self._fused is not None:
            self._fused.write_back()
        super().save(path, exclude, include)

    def _online_step(self, callback: BaseCallback, log_interval: int | None) -> bool:
        """
        One environment step of every env, and the updates it makes ready. False: stop training.

        The step's two halves are the engine's (the Python step, or the compiled one of
        :mod:`sb3_tocla.common.fused_step` where it applies): :meth:`_act` before the env's step,
        :meth:`_learn_from` after it; the rest is the same for both.
        """
        assert self.env is not None and self.exploration_stds is not None and self._learner is not None
        n_envs = self.n_envs
        self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
        if self._scheduled_learning_rates:
            self._set_learning_rates()

        obs = self._last_obs
        assert isinstance(obs, np.ndarray)
        actions, learned_actions, acted_std = self._act(obs) if self._fused is None else self._fused_act(obs)
        new_obs, rewards, dones, infos = self.env.step(actions.reshape((n_envs, *self.action_space.shape)))
        self.num_timesteps += n_envs
        reward_list = rewards.tolist()
        # one sum each (a sum of finite values may overflow: the slow check then finds nothing)
        if not (math.isfinite(sum(reward_list)) and math.isfinite(new_obs.sum())):
            self._refuse_env_output(new_obs, rewards)
        self._update_info_buffer(infos, dones)

        # Bootstrap value of S_{t+1}: 0 if terminated, V(S_{t+1}) otherwise, also at a time-limit
        # truncation, where the VecEnv has already reset and S_{t+1} is the terminal observation
        # (with bootstrap_time_limits=False a truncation counts as a termination).
        done_list = dones.tolist()
        any_done = True in done_list
        terminated = list(done_list)
        next_obs = new_obs
        if any_done:
            next_obs = new_obs.copy()
            for i in range(n_envs):
                if done_list[i] and self.bootstrap_time_limits and infos[i].get("TimeLimit.truncated", False):
                    terminated[i] = False
                    next_obs[i] = infos[i]["terminal_observation"]
                    if not np.isfinite(next_obs[i]).all():
                        self._refuse_env_output(next_obs, rewards, "terminal observation")
        truncated = [done_list[i] and not terminated[i] for i in range(n_envs)]
        if self._fused is None:
            self._learn_from(obs, learned_actions, rewards, new_obs, next_obs, terminated, truncated)
        else:
            self._fused_learn_from(obs, learned_actions, reward_list[0], new_obs, next_obs, terminated[0], truncated[0])

        self._end_step(done_list, log_interval, acted_std)
        return self._finish_step(new_obs, dones, callback, locals())

    def _act(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, float | None]:
        """
        The Python step's action: A_t = clip(mu(S_t) + N(0, sigma^2), low, high) for every env.

        :param obs: the raw observations S_t, shape (n_envs, obs_dim)
        :return: the clipped actions (float32, (n_envs, act_dim)), the actions the actor rule learns
            from (see ``_actor_learns_from``), and None (the learned sigma's mean is read at the step's end)
        """
        learner = self._learner
        assert learner is not None and self._pending is not None
        n_envs = self.n_envs
        pending = self._pending
        # The first update of an env in this step, if any, is on its oldest waiting state (S_t when
        # none waits). mu and V of those states come from the same forward passes as mu(S_t) and
        # V(S_{t+1}), with the same weights, and a learner may reuse them: actor_rows and
        # critic_rows say where each env's oldest state is in those passes.
        # (A learner that does not reuse them is asked for mu(S_t) and V(S_{t+1}) only.)
        reuse = learner.reuses_passes
        heads = [pending[i][0][0] if pending[i] else obs[i : i + 1] for i in range(n_envs)] if reuse else []
        waiting = [i for i in range(n_envs) if pending[i]] if reuse else []
        actor_rows = self._env_rows
        if waiting:
            actor_rows = actor_rows.copy()
            actor_rows[waiting] = np.arange(n_envs, n_envs + len(waiting))
        self._acted_passes = (heads, actor_rows)

        means, finite = learner.means(np.concatenate([obs, *(heads[i] for i in waiting)]) if waiting else obs)
        actions = means[:n_envs]
        self._check_finite(finite, "actor", "its output is", actions, step=self.num_timesteps + n_envs, hint=False)
        noise = self._noise_rng.standard_normal(actions.shape, dtype=np.float32)
        noise *= self._stds_column if learner.stds is None else learner.stds[:n_envs]
        actions += noise
        # the policy-gradient score needs the sampled action: log N(clip(A); mu, sigma^2) has a
        # score whose mean is not zero near the bounds
        learned_actions = actions.copy() if self._actor_learns_from == "sampled" else actions
        np.minimum(np.maximum(actions, self._action_low, out=actions), self._action_high, out=actions)
        return actions, learned_actions, None

    def _learn_from(
        self,
        obs: np.ndarray,
        learned_actions: np.ndarray,
        rewards: np.ndarray,
        new_obs: np.ndarray,
        next_obs: np.ndarray,
        terminated: list[bool],
        truncated: list[bool],
    ) -> None:
        """
        The Python step's learning from every env's transition: the running statistics, the reward
        scaling, V(S'), the return estimators, and the update rounds of the states whose targets became ready.

        :param obs: the raw S_t the actions were taken in, shape (n_envs, obs_dim)
        :param learned_actions: the actions the actor rule learns from, shape (n_envs, act_dim)
        :param rewards: the env's rewards, shape (n_envs,)
        :param new_obs: the S' the env returned (the next episode's first where one ended): the statistics take it
        :param next_obs: the S' to bootstrap from (the terminal observation where a time limit's end is bootstrapped)
        :param terminated: whether V(S') counts as 0, per env
        :param truncated: whether the episode was cut short (and S' is bootstrapped), per env
        """
        learner = self._learner
        assert learner is not None and self._return_estimators is not None and self._pending is not None
        n_envs = self.n_envs
        pending = self._pending
        heads, actor_rows = self._acted_passes
        reuse = learner.reuses_passes
        critic_rows = self._critic_rows
        reward_list = rewards.tolist()
        if self._running_statistics:
            self.policy.update_observation_statistics(new_obs)
        if self._reward_scaler is not None and self.scale_rewards:
            dones = np.array([t or c for t, c in zip(terminated, truncated, strict=True)])
            reward_list = self._reward_scaler.scale(rewards, dones).tolist()
        next_values, finite = learner.values(np.concatenate([next_obs, *heads]) if reuse else next_obs)
        self._check_finite(finite, "critic", "V(S') is", next_values[:n_envs], hint=False)

        # Each env's estimator hands out the targets that became ready, oldest first, each paired
        # with the oldest waiting (S, A).
        self._observe_transitions(obs, reward_list, next_obs, terminated)
        next_value_list = next_values.tolist()
        ready: list[list[tuple[np.ndarray, np.ndarray, float]]] = []
        for i in range(n_envs):
            env_pending = pending[i]
            env_pending.append((obs[i : i + 1], learned_actions[i : i + 1]))
            targets = self._return_estimators[i].step(reward_list[i], next_value_list[i], terminated[i], truncated[i])
            ready.append([(*env_pending.popleft(), target) for _, target in targets])

        # Updates: one critic step (and the actor's steps) per round, each round taking at most one
        # ready state per env, oldest first (an episode end flushes up to K states of an env). The
        # first round's states are the heads above.
        for r in range(max(map(len, ready))):
            envs = [i for i in range(n_envs) if len(ready[i]) > r]
            samples = [ready[i][r] for i in envs]
            if len(samples) == 1:
                sample_obs, sample_actions = samples[0][0], samples[0][1]
            else:
                sample_obs = np.concatenate([s[0] for s in samples])
                sample_actions = np.concatenate([s[1] for s in samples])
            every_env = len(envs) == n_envs
            self._update_round(
                sample_obs,
                sample_actions,
                np.array([s[2] for s in samples]),
                self.exploration_stds if every_env else self.exploration_stds[envs],
                None
                if r > 0 or not reuse
                else (critic_rows, actor_rows)
                if every_env
                else (critic_rows[envs], actor_rows[envs]),
            )

    def _fused_act(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, float | None]:
        """
        :meth:`_act` for one env with the compiled step (:mod:`sb3_tocla.common.fused_step`), in one compiled call.

        :param obs: the raw observation S_t, shape (1, obs_dim)
        :return: the clipped action, the action the actor rule learns from, and the mean of the
            learned sigma acted with (None where sigma is scheduled)
        """
        fused = self._fused
        assert fused is not None and self.exploration_stds is not None
        noise = self._noise_rng.standard_normal(self._action_low.shape, dtype=np.float32)
        actions, learned_actions, finite, acted_std = fused.act(obs, noise, float(self.exploration_stds[0]))
        if not finite:
            self._check_finite(False, "actor", "its output is", fused.means, step=self.num_timesteps + 1, hint=False)
        return actions, learned_actions, acted_std if fused.learns_std else None

    def _fused_learn_from(
        self,
        obs: np.ndarray,
        learned_actions: np.ndarray,
        reward: float,
        new_obs: np.ndarray,
        next_obs: np.ndarray,
        terminated: bool,
        truncated: bool,
    ) -> None:
        """:meth:`_learn_from` for one env with the compiled step, in one compiled call (the arguments are one env's)."""
        assert self._fused is not None and self.exploration_stds is not None
        sigma = float(self.exploration_stds[0])
        status, value = self._fused.learn(obs, learned_actions, reward, new_obs, next_obs, terminated, truncated, sigma)
        if status:
            self._refuse_fused_result(status, value)

    def _end_step(self, done_list: list[bool], log_interval: int | None, acted_std: float | None) -> None:
        """
        A step's episode ends (the algorithm's hook, the learner's traces, sigma's episode decay, the
        logs), sigma's step decay and the learned sigma's statistics.

        :param done_list: whether each env's episode ended
        :param log_interval: dump the logs every ``log_interval`` finished episodes (None: never)
        :param acted_std: the mean of the learned sigma acted with, from the compiled step (None: read
            from the learner, or sigma is scheduled)
        """
        learner, fused, stds = self._learner, self._fused, self.exploration_stds
        assert learner is not None and stds is not None
        per_step = self.exploration_decay_per == "step"
        any_done = True in done_list
        if any_done:
            for i, done in enumerate(done_list):
                if done:
                    self._on_episode_end(i)
                    learner.episode_ended()
                    if not per_step:
                        stds[i] = max(self.exploration_std_min, stds[i] * self.exploration_decay)
                    self._episode_num += 1
                    if log_interval is not None and self._episode_num % log_interval == 0:
                        if fused is not None:
                            fused.write_back()
                        self.dump_logs()
                        if fused is not None:
                            fused.read_stats()
        if per_step:
            if fused is None:
                np.maximum(self.exploration_std_min, stds * self.exploration_decay, out=stds)
            else:  # np.maximum's arithmetic on the one sigma (the compiled step takes sigma itself: no column)
                stds[0] = max(self.exploration_std_min, stds[0] * self.exploration_decay)
        if any_done or per_step:
            if fused is None:
                self._stds_column = stds.astype(np.float32)[:, None]
            # a plain attribute: nn.Module's __setattr__ would look for a parameter of that name first
            self.policy.__dict__["exploration_std"] = float(stds[0])
        if fused is not None:
            if acted_std is not None:
                self._count_learned_std(acted_std)
        elif learner.stds is not None:
            acted_stds = learner.stds[: self.n_envs].ravel().tolist()  # numpy's mean costs more than a small update
            self._count_learned_std(sum(acted_stds) / len(acted_stds))

    def _finish_step(self, new_obs: np.ndarray, dones: np.ndarray, callback: BaseCallback, step_locals: dict) -> bool:
        """The end of a step: the next observation, and the callbacks (which see the step's locals)."""
        self._last_obs = new_obs  # type: ignore[assignment]
        self._last_episode_starts = dones
        if self._vec_normalize_env is not None:
            self._last_original_obs = self._vec_normalize_env.get_original_obs()
        callback.update_locals(step_locals)
        return callback.on_step()

    def _refuse_fused_result(self, status: int, value: float) -> None:
        """Raise the error :meth:`_online_step` raises for what the compiled step found not finite or invalid."""
        from sb3_tocla.common.fused_step import ACTOR_NOT_FINITE, CRITIC_NOT_FINITE, INVALID_NORMAL, VALUE_NOT_FINITE

        if status == VALUE_NOT_FINITE:
            self._check_finite(False, "critic", "V(S') is", np.array([value]), hint=False)
        if status == CRITIC_NOT_FINITE:
            self._check_finite(False, "critic", "its loss is", value)
        if status == ACTOR_NOT_FINITE:
            self._check_finite(False, "actor", "its loss is", value)
        if status == INVALID_NORMAL:
            from sb3_tocla.common.fast_recipe import _INVALID_NORMAL

            self._learner._check(_INVALID_NORMAL)  # type: ignore[union-attr]
        raise AssertionError(f"unknown status {status} of the compiled step")

    def _refuse_env_output(self, obs: np.ndarray, rewards: np.ndarray, what: str = "observation") -> None:
        """
        Raise a ValueError naming the env, the step and which of observation and reward is not finite
        (not a DivergenceError: the networks are not at fault).

        :param obs: the observations the envs returned, shape (n_envs, obs_dim)
        :param rewards: the rewards, shape (n_envs,)
        :param what: what ``obs`` holds, for the message
        """
        assert self.env is not None
        for i in range(len(obs)):
            for name, value in ((what, obs[i]), ("reward", rewards[i])):
                if not np.isfinite(value).all():
                    raise ValueError(
                        f"The environment {self._env_name(i)} (env {i} of {self.n_envs}) returned a {name} that is "
                        f"not finite at step {self.num_timesteps}: {value}. The algorithm learns only from finite "
                        "observations and rewards: fix the environment, or wrap it to replace such values."
                    )

    def _env_name(self, index: int) -> str:
        assert self.env is not None
        spec = self.env.get_attr("spec", [index])[0]
        return spec.id if spec is not None else type(self.env.get_attr("unwrapped", [index])[0]).__name__

    def _update_round(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        targets: np.ndarray,
        stds: np.ndarray,
        rows: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """
        One critic step toward ``targets`` and the actor rule's steps, on a batch of ready states.

        :param obs: the states' raw observations, shape (m, obs_dim)
        :param actions: the actions taken, float32, shape (m, act_dim)
        :param targets: the critic's targets, float64, shape (m,)
        :param stds: the sigma each action was drawn with, shape (m,)
        :param rows: where these states are in this step's passes of the critic and of the actor
            (no step has been taken since them), or None
        """
        assert self._learner is not None
        if self._critic_learns_online:
            values = self._learner.critic_step(obs, targets, None if rows is None else rows[0])
        else:
            values = self._learner.values(obs)[0]
        advantages = targets - values
        advantage_list = advantages.tolist()
        critic_loss = 0.5 * sum(a * a for a in advantage_list) / len(advantage_list)
        self._check_finite(math.isfinite(critic_loss), "critic", "its loss is", critic_loss)

        self._update_actor(obs, actions, advantages, stds, None if rows is None else rows[1])

        self._n_updates += 1
        stats = self._stats
        stats["critic_loss"] += critic_loss * len(targets)
        stats["td_error"] += sum(advantage_list)
        stats["positive"] += sum(a > 0.0 for a in advantage_list)
        stats["samples"] += len(targets)

    def _actor_step(self, obs: np.ndarray, actions: np.ndarray, weights: np.ndarray, rows: np.ndarray | None) -> bool:
        """
        One actor step on mean_i w_i 0.5 ||mu(S_i) - A_i||^2 (samples with w_i = 0 skipped; none
        left: no step, so that Adam's momentum does not move the weights on its own).

        :param obs: raw observations, shape (m, obs_dim)
        :param actions: the actions to move toward, shape (m, act_dim)
        :param weights: one weight per sample, shape (m,)
        :param rows: where these states are in this step's actor pass, or None
        :return: whether a step was taken
        """
        assert self._learner is not None
        n_samples = len(weights)
        if 0.0 in weights.tolist():  # a list: numpy's all() costs more than a small update
            active = np.flatnonzero(weights)
            if active.size == 0:
                return False
            obs, actions, weights = obs[active], actions[active], weights[active]
            rows = None if rows is None else rows[active]
        actor_loss = self._learner.actor_step(obs, actions, weights, n_samples, rows)
        self._check_finite(math.isfinite(actor_loss), "actor", "its loss is", actor_loss)
        self._count_actor_step(actor_loss)
        return True

    def _check_finite(
        self, finite: bool, network: str, what: str, value: object, step: int | None = None, hint: bool = True
    ) -> None:
        """
        Raise :class:`DivergenceError` unless ``finite``, naming the network, the step and what was not finite.

        :param finite: whether the value is finite
        :param network: ``"actor"`` or ``"critic"``
        :param what: what was not finite, e.g. ``"its loss is"``
        :param value: the value, shown in the message (formatted only then: this runs at every step)
        :param step: the step to name (default: ``num_timesteps``)
        :param hint: advise a smaller learning rate of that network
        """
        if not finite:
            advice = f" Try a smaller {network}_learning_rate." if hint else ""
            step = self.num_timesteps if step is None else step
            raise DivergenceError(f"The {network} diverged at step {step}: {what} {value}.{advice}")
