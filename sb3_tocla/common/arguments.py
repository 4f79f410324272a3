"""The online loop's constructor arguments: the recipe's values for those left at None, and their checks.

Each refusal names the parameter and what is allowed, before the env is made, so that a bad value
fails at once.
"""

from __future__ import annotations

import os
import warnings
from typing import Any

from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import VecNormalize

from sb3_tocla.common.checks import (
    FLATTEN_ADVICE,
    check_bool,
    check_integer,
    check_learning_rate,
    check_positive,
    check_range,
)
from sb3_tocla.common.obgd import ObGD
from sb3_tocla.common.policies import OBSERVATION_NORMALIZATIONS, OnlineActorCriticPolicy
from sb3_tocla.common.recipes import recipe_policy_kwargs

__all__ = ["RECIPE_ARGUMENTS", "check_no_double_normalization", "check_policy", "loop_arguments"]

#: the loop's arguments that take the recipe's value where they are left at None
RECIPE_ARGUMENTS = (
    "actor_learning_rate",
    "critic_learning_rate",
    "exploration_std",
    "exploration_decay",
    "exploration_std_min",
    "exploration_decay_per",
    "normalize_observations",
    "scale_rewards",
)


def check_policy(algorithm: str, policy: object, policy_aliases: dict[str, type[BasePolicy]]) -> None:
    """
    Refuse a policy that is neither one of the algorithm's names nor an ``OnlineActorCriticPolicy`` subclass.

    :param algorithm: the algorithm's name, for the message
    :param policy: the ``policy`` argument
    :param policy_aliases: the names the algorithm takes
    """
    if policy in ("MultiInputPolicy", "CnnPolicy"):
        raise ValueError(f"{algorithm} has no {policy!r}, only 'MlpPolicy': {FLATTEN_ADVICE}")
    if isinstance(policy, str) and policy not in policy_aliases:
        raise ValueError(f"policy must be one of {sorted(policy_aliases)} or a policy class, got {policy!r}")
    if not isinstance(policy, str) and not (isinstance(policy, type) and issubclass(policy, OnlineActorCriticPolicy)):
        raise ValueError(f"policy must be 'MlpPolicy' or a subclass of OnlineActorCriticPolicy, got {policy!r}")


def loop_arguments(settings: dict[str, Any], recipe: str | None, learns_std: bool, given: dict[str, Any]) -> dict[str, Any]:
    """
    The loop's arguments, those left at None with the recipe's values, checked.

    :param settings: the recipe's value of each argument (:func:`~sb3_tocla.common.recipes.recipe_settings`)
    :param recipe: None or ``"streaming"``
    :param learns_std: whether the algorithm's actor learns sigma by the policy gradient (AC, FAC, StreamAC)
    :param given: the arguments as passed: those of :data:`RECIPE_ARGUMENTS`, ``gamma``,
        ``bootstrap_time_limits``, ``stats_window_size``, ``verbose``, ``seed``, ``tensorboard_log``
        and ``policy_kwargs``
    :return: the same names with their values, ``policy_kwargs`` merged over the recipe's
    """
    values = dict(given)
    for name in RECIPE_ARGUMENTS:
        if values[name] is None:
            values[name] = settings[name]
    check_learning_rate("actor_learning_rate", values["actor_learning_rate"])
    check_learning_rate("critic_learning_rate", values["critic_learning_rate"])
    check_range("gamma", values["gamma"], 0.0, 1.0)
    check_positive("exploration_std", values["exploration_std"])
    check_positive("exploration_std_min", values["exploration_std_min"])
    if values["exploration_std_min"] > values["exploration_std"]:
        raise ValueError(
            f"exploration_std_min must be at most exploration_std ({values['exploration_std']!r}), "
            f"got {values['exploration_std_min']!r}"
        )
    check_range("exploration_decay", values["exploration_decay"], 0.0, 1.0, low_open=True)
    normalize_observations = values["normalize_observations"]
    if not any(
        normalize_observations is v or (isinstance(v, str) and normalize_observations == v) for v in OBSERVATION_NORMALIZATIONS
    ):
        raise ValueError(
            f"normalize_observations must be True, False, 'bounds', 'running' or 'none', got {normalize_observations!r}"
        )
    if values["exploration_decay_per"] not in ("episode", "step"):
        raise ValueError(f"exploration_decay_per must be 'episode' or 'step', got {values['exploration_decay_per']!r}")
    check_bool("scale_rewards", values["scale_rewards"])
    check_bool("bootstrap_time_limits", values["bootstrap_time_limits"])
    check_integer("stats_window_size", values["stats_window_size"], 1)
    check_integer("verbose", values["verbose"], 0)
    if values["seed"] is not None:
        check_integer("seed", values["seed"], 0)
    tensorboard_log = values["tensorboard_log"]
    if tensorboard_log is not None and not isinstance(tensorboard_log, (str, os.PathLike)):
        raise ValueError(f"tensorboard_log must be None or a folder path, got {tensorboard_log!r}")
    policy_kwargs = values["policy_kwargs"]
    if policy_kwargs is not None and not isinstance(policy_kwargs, dict):
        raise ValueError(f"policy_kwargs must be None or a dict, got {policy_kwargs!r}")
    values["policy_kwargs"] = recipe_policy_kwargs(recipe, learns_std, policy_kwargs)
    optimizer_class = (values["policy_kwargs"] or {}).get("optimizer_class")
    learning_rates_given = given["actor_learning_rate"] is not None and given["critic_learning_rate"] is not None
    if (
        recipe is not None
        and not learning_rates_given
        and isinstance(optimizer_class, type)
        and not issubclass(optimizer_class, ObGD)
    ):
        warnings.warn(
            f"recipe={recipe!r} with optimizer_class={optimizer_class.__name__}: the recipe's learning rates "
            f"(actor {values['actor_learning_rate']}, critic {values['critic_learning_rate']}) are ObGD's step sizes; "
            "give actor_learning_rate and critic_learning_rate for this optimiser",
            stacklevel=4,
        )
    return values


def check_no_double_normalization(
    vec_normalize: VecNormalize | None, observation_normalization: str, scale_rewards: bool
) -> None:
    """
    Refuse a ``VecNormalize`` under a model that normalises by itself, which would normalise twice.

    :param vec_normalize: the model's ``VecNormalize`` wrapper, or None
    :param observation_normalization: the policy's normalisation of the observations
    :param scale_rewards: whether the model scales the rewards
    """
    if vec_normalize is None:
        return
    if observation_normalization == "running" and vec_normalize.norm_obs:
        raise ValueError(
            "normalize_observations='running' normalises observations itself, and the env is a VecNormalize that "
            "normalises them too: use one (VecNormalize(norm_obs=False) or normalize_observations=False)"
        )
    if scale_rewards and vec_normalize.norm_reward:
        raise ValueError(
            "scale_rewards=True scales rewards itself, and the env is a VecNormalize that scales them too: use one "
            "(VecNormalize(norm_reward=False) or scale_rewards=False)"
        )
