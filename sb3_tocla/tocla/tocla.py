"""TOCLA: True Online Continuous Learning Automation (Forward TD(lambda) critic, CACLA actor)."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_tocla.cacla.cacla import CaclaActor
from sb3_tocla.common.forward_td import ForwardTDCritic
from sb3_tocla.common.online import OnlineActorCritic
from sb3_tocla.common.policies import OnlineActorCriticPolicy
from sb3_tocla.tocla.policies import MlpPolicy


class TOCLA(ForwardTDCritic, CaclaActor, OnlineActorCritic):
    """
    TOCLA, the True Online Continuous Learning Automation (the TOCLA paper, SSCI 2020).

    The critic learns by Forward TD(lambda), as in :class:`~sb3_tocla.FAC`: each state S_p is updated
    K steps late (or at the end of its episode) toward its K-bounded lambda-return U. At that moment
    the actor follows the CACLA rule: if U - V(S_p) > 0 (computed before the critic step), one step on
    0.5 ||mu(S_p) - A_p||^2 with the stored action A_p.

    :param policy: the policy model to use (``"MlpPolicy"`` or a policy class)
    :param env: the environment to learn from (if registered in Gym, can be str)
    :param actor_learning_rate: step size of the actor (Adam, or ObGD with the recipe), a float or a schedule of the
        remaining progress (None: the recipe's; without one the paper's Table III value)
    :param critic_learning_rate: step size of the critic (None: the recipe's; without one Table III's)
    :param gamma: discount factor, in [0, 1]
    :param td_lambda: lambda of the Forward TD(lambda) critic, in [0, 1] (None: the recipe's 0.8; without one Table III's)
    :param return_horizon: K, the number of steps after which a state is updated toward its
        K-bounded lambda-return; None derives it: the smallest K with (gamma lambda)^K <= horizon_eta
    :param horizon_eta: the cut-off weight that derives K, in (0, 1)
    :param max_return_horizon: the cap of the derived K
    :param variance_scaled: CACLA+Var: repeat the actor step ceil(delta / sqrt(var)) times, with var a
        running average of delta^2 (van Hasselt and Wiering, 2007)
    :param actor_update: ``"online"`` (the paper's equations) or ``"episode_replay"`` (the paper's
        authors' code: the actor learns at episode ends from a replay buffer); see :class:`~sb3_tocla.CACLA`
    :param replay_buffer_size: ``"episode_replay"``: the samples kept (the latest ones)
    :param replay_gradient_steps: ``"episode_replay"``: the actor's minibatch steps at each episode end
    :param replay_batch_size: ``"episode_replay"``: the samples drawn for each step (those with delta > 0 count)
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
        actor_learning_rate=2.59986294e-3,
        critic_learning_rate=1.125209337e-3,
        td_lambda=0.5306405172,
    )

    def __init__(
        self,
        policy: str | type[OnlineActorCriticPolicy] = "MlpPolicy",
        env: GymEnv | str | None = None,
        actor_learning_rate: float | Schedule | None = None,
        critic_learning_rate: float | Schedule | None = None,
        gamma: float = 0.99,
        td_lambda: float | None = None,
        return_horizon: int | None = None,
        horizon_eta: float = 0.01,
        max_return_horizon: int = 50,
        variance_scaled: bool = False,
        actor_update: str = "online",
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
        self._set_forward_td(td_lambda, return_horizon, horizon_eta, max_return_horizon)
        self._set_cacla_actor(
            variance_scaled,
            actor_update,
            replay_buffer_size,
            replay_gradient_steps,
            replay_batch_size,
            replay_max_grad_norm,
            seed,
        )
        if _init_setup_model:
            self._setup_model()
