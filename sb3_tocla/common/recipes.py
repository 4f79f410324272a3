"""Named settings of the algorithms: the paper's (the default) and the streaming recipe.

An argument left at None takes its value from the algorithm's recipe: with ``recipe=None`` the
paper's (Table III's learning rates and lambda, the episode-wise exploration schedule, bound
scaling of observations); with ``recipe="streaming"`` the streaming recipe of docs/streaming.md
(128-128 networks with parameter-free layer normalisation and LeakyReLU, sparse initialisation, the
overshooting-bounded step ObGD, running normalisation of observations and scaling of rewards, a
learned state-dependent sigma with an entropy term for the policy-gradient algorithms). A value the
user gives always wins, and ``policy_kwargs`` entries override the recipe's policy settings one by one.
"""

from __future__ import annotations

from typing import Any

from torch import nn

from sb3_tocla.common.obgd import ObGD

__all__ = ["PAPER_SETTINGS", "RECIPES", "STREAMING_SETTINGS", "recipe_policy_kwargs", "recipe_settings"]

#: the names ``recipe`` takes, besides None
RECIPES = ("streaming",)

#: the paper's settings shared by the four algorithms (their learning rates and lambda are each one's own)
PAPER_SETTINGS: dict[str, Any] = dict(
    exploration_std=1.0,
    exploration_decay=0.9995,
    exploration_std_min=0.1,
    exploration_decay_per="episode",
    normalize_observations=True,
    scale_rewards=False,
    entropy_coef=0.0,
)

#: the streaming recipe's settings: ObGD's step size alpha = 1 for both networks, lambda 0.8, the
#: statistics of VecNormalize(norm_obs=True, norm_reward=True); for the CACLA rule (which has no
#: gradient for sigma) a sigma scheduled by steps, 0.5 down to 0.1 in 80k steps
STREAMING_SETTINGS: dict[str, Any] = dict(
    actor_learning_rate=1.0,
    critic_learning_rate=1.0,
    td_lambda=0.8,
    exploration_std=0.5,
    exploration_decay=0.99998,
    exploration_std_min=0.1,
    exploration_decay_per="step",
    normalize_observations="running",
    scale_rewards=True,
    entropy_coef=0.01,
)


def check_recipe(recipe: str | None) -> None:
    """
    Refuse an unknown recipe, naming the ones there are.

    :param recipe: None or one of :data:`RECIPES`
    """
    if recipe is not None and recipe not in RECIPES:
        raise ValueError(f"recipe must be None (the paper's settings) or one of {list(RECIPES)}, got {recipe!r}")


def recipe_settings(recipe: str | None, algorithm_defaults: dict[str, Any]) -> dict[str, Any]:
    """
    The values that the arguments left at None take.

    :param recipe: None (the paper's) or ``"streaming"``
    :param algorithm_defaults: the algorithm's own paper values (its Table III learning rates and lambda)
    :return: a value per argument name
    """
    check_recipe(recipe)
    settings = {**PAPER_SETTINGS, **algorithm_defaults}
    if recipe == "streaming":
        settings.update(STREAMING_SETTINGS)
    return settings


def recipe_policy_kwargs(recipe: str | None, learn_std: bool, policy_kwargs: dict[str, Any] | None) -> dict[str, Any] | None:
    """
    The policy's keyword arguments: the recipe's, each overridden by the user's.

    :param recipe: None or ``"streaming"``
    :param learn_std: whether the algorithm learns sigma by the policy gradient (AC, FAC, StreamAC)
    :param policy_kwargs: the user's ``policy_kwargs``
    :return: the merged keyword arguments (the user's own, unchanged, without a recipe); where the
        user names an optimiser other than ObGD, the recipe's ObGD arguments (``kappa``) are left out
    """
    if recipe != "streaming":
        return policy_kwargs
    user = policy_kwargs or {}
    streaming: dict[str, Any] = dict(
        net_arch=[128, 128],
        activation_fn=nn.LeakyReLU,
        layer_norm=True,
        init_sparsity=0.9,
        optimizer_class=ObGD,
        optimizer_kwargs=dict(kappa=3.0),
        critic_optimizer_kwargs=dict(kappa=2.0),
        learn_std=learn_std,
        squash_mean=False,
    )
    optimizer_class = user.get("optimizer_class", ObGD)
    if not (isinstance(optimizer_class, type) and issubclass(optimizer_class, ObGD)):
        # kappa is ObGD's: another optimiser gets its own defaults, or the arguments the user gives it
        del streaming["optimizer_kwargs"], streaming["critic_optimizer_kwargs"]
    return {**streaming, **user}
