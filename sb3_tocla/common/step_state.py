"""What a step engine works on during one ``learn()``: the online step's explicit state.

The model builds a :class:`StepState` when ``learn()`` starts
(:meth:`~sb3_tocla.common.online.OnlineActorCritic._setup_learn`) and hands it to the engine that
does the step's computing: the Python step (:class:`~sb3_tocla.common.python_step.PythonStep`) or
the compiled one (:class:`~sb3_tocla.common.fused_step.FusedStep`). The engines read and change this
state only, never the model's attributes; the model's objects that are saved with it (the waiting
states, the return estimators, sigma, the reward scaler, the noise generator, the statistics) are
the same objects here, so that what an engine changes is what ``save()`` writes.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from sb3_tocla.common.learners import DivergenceError, Learner
from sb3_tocla.common.normalization import ReturnScaler
from sb3_tocla.common.train_log import TrainStats

__all__ = ["ReturnEstimator", "StepState", "check_finite", "refuse_env_output"]


class ReturnEstimator(Protocol):
    """What the loop needs of a critic target: see :mod:`sb3_tocla.common.lambda_return`."""

    horizon: int

    def reset(self) -> None: ...

    def step(self, reward: float, next_value: float, terminated: bool, truncated: bool) -> list[tuple[int, float]]: ...


#: the algorithm's actor update on a round of ready samples: (obs, actions, advantages, sigmas, rows)
UpdateActor = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, "np.ndarray | None"], None]
#: what an algorithm that keeps transitions is given at every step: (obs, rewards, next_obs, terminated)
ObserveTransitions = Callable[[np.ndarray, Sequence[float], np.ndarray, Sequence[bool]], None]


@dataclass
class StepState:
    """
    The state of the online step during one ``learn()``.

    :param learner: the networks' computations (autograd or compiled kernels)
    :param estimators: each env's return estimator (the critic target: TD(0) or the K-bounded lambda-return)
    :param pending: each env's waiting (S, A) pairs, oldest first, whose targets are not ready yet
    :param stds: each env's scheduled exploration sigma (the model's ``exploration_stds``, changed in place)
    :param noise_rng: the generator of the exploration noise
    :param action_low: the action box's lower bounds, float32, flat
    :param action_high: its upper bounds
    :param running_statistics: whether the policy's running observation statistics take every S'
    :param reward_scaler: the running scaler of the rewards, or None
    :param stats: the sums and counters the logger reads
    :param learns_from: the action the actor rule learns from: ``"executed"`` (clipped, as the env
        received it) or ``"sampled"`` (mu + noise itself, for the policy-gradient score)
    :param compiled_rule: the actor rule's name for the compiled step (``"cacla"`` or ``"score"``),
        or None where it has none
    :param critic_learns_online: whether the critic steps toward each target when it is ready
    :param entropy_coef: the entropy term's coefficient of the score step
    :param gamma: the discount factor
    :param update_actor: the algorithm's actor update on a round of ready samples
    :param observe_transitions: called with every step's transitions before any update
    """

    learner: Learner
    estimators: list[ReturnEstimator]
    pending: list[deque]
    stds: np.ndarray
    noise_rng: np.random.Generator
    action_low: np.ndarray
    action_high: np.ndarray
    running_statistics: bool
    reward_scaler: ReturnScaler | None
    stats: TrainStats
    learns_from: str
    compiled_rule: str | None
    critic_learns_online: bool
    entropy_coef: float
    gamma: float
    update_actor: UpdateActor
    observe_transitions: ObserveTransitions
    #: the number of envs
    n_envs: int = field(init=False)

    def __post_init__(self) -> None:
        self.n_envs = len(self.estimators)


def check_finite(finite: bool, network: str, what: str, value: object, step: int, hint: bool = True) -> None:
    """
    Raise :class:`~sb3_tocla.common.learners.DivergenceError` unless ``finite``, naming the network,
    the step and what was not finite.

    :param finite: whether the value is finite
    :param network: ``"actor"`` or ``"critic"``
    :param what: what was not finite, e.g. ``"its loss is"``
    :param value: the value, shown in the message (formatted only then: this runs at every step)
    :param step: the step to name
    :param hint: advise a smaller learning rate of that network
    """
    if not finite:
        advice = f" Try a smaller {network}_learning_rate." if hint else ""
        raise DivergenceError(f"The {network} diverged at step {step}: {what} {value}.{advice}")


def refuse_env_output(env: VecEnv, obs: np.ndarray, rewards: np.ndarray, step: int, what: str = "observation") -> None:
    """
    Raise a ValueError naming the env, the step and which of observation and reward is not finite
    (not a DivergenceError: the networks are not at fault).

    :param env: the vectorised env
    :param obs: the observations the envs returned, shape (n_envs, obs_dim)
    :param rewards: the rewards, shape (n_envs,)
    :param step: the step to name
    :param what: what ``obs`` holds, for the message
    """
    for i in range(len(obs)):
        for name, value in ((what, obs[i]), ("reward", rewards[i])):
            if not np.isfinite(value).all():
                spec = env.get_attr("spec", [i])[0]
                env_name = spec.id if spec is not None else type(env.get_attr("unwrapped", [i])[0]).__name__
                raise ValueError(
                    f"The environment {env_name} (env {i} of {env.num_envs}) returned a {name} that is "
                    f"not finite at step {step}: {value}. The algorithm learns only from finite "
                    "observations and rewards: fix the environment, or wrap it to replace such values."
                )
