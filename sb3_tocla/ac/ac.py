"""AC: the one-step actor-critic (TD(0) critic, Gaussian policy-gradient actor)."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_tocla.ac.policies import MlpPolicy
from sb3_tocla.common.checks import check_finite_number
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
    :param actor_learning_rate: step size of the actor (Adam, or ObGD with the recipe), a float or a schedule of the
        remaining progress (None: the recipe's; without one the paper's Table III value)
    :param critic_learning_rate: step size of the critic (None: the recipe's; without one Table III's)
    :param gamma: discount factor, in [0, 1]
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
    :param entropy_coef: beta of the entropy term beta sign(delta) H(pi(S)) of the policy gradient,
        which has a gradient only where sigma is learned (``policy_kwargs`` ``learn_std``) (None: the
        recipe's 0.01; 0 without a recipe)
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
        actor_learning_rate=5.309958359e-4,
        critic_learning_rate=8.687286902e-4,
    )
    # the policy gradient's score step, on the sampled action A_t (not the clipped one the env received)
    _actor_rule_kind: ClassVar[str] = "score"

    def __init__(
        self,
        policy: str | type[OnlineActorCriticPolicy] = "MlpPolicy",
        env: GymEnv | str | None = None,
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
        entropy_coef: float | None = None,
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
        self.entropy_coef = self._setting("entropy_coef", entropy_coef)
        check_finite_number("entropy_coef", self.entropy_coef)
        if _init_setup_model:
            self._setup_model()

    def _make_return_estimator(self) -> OneStepReturn:
        # critic target: R_{t+1} + gamma V(S_{t+1})
        return OneStepReturn(self.gamma)
