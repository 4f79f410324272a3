"""Checks of constructor arguments: each refusal names the parameter and what is allowed."""

from __future__ import annotations

import io
import json
import math
import pathlib
import zipfile

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.type_aliases import Schedule

__all__ = [
    "FLATTEN_ADVICE",
    "check_bool",
    "check_integer",
    "check_learning_rate",
    "check_positive",
    "check_range",
    "check_saved_by",
    "check_spaces",
    "saved_algorithm",
]


#: what to do with a Dict observation space, for the messages that refuse one
FLATTEN_ADVICE = (
    "Dict (and other nested) observation spaces are not supported: the networks take one flat vector. Flatten the "
    "observations with gymnasium.wrappers.FlattenObservation(env) and use 'MlpPolicy'"
)


def check_spaces(algorithm: str, observation_space: spaces.Space, action_space: spaces.Space) -> None:
    """
    Refuse spaces the algorithms cannot learn with: the observation space must be a flat Box (shape
    (n,), any n), the action space a Box with finite bounds (the actor's mean is squashed into them),
    of any shape (the networks see it flattened, as SAC's do).

    :param algorithm: the algorithm's name, for the message
    :param observation_space: the env's observation space
    :param action_space: the env's action space
    """
    if isinstance(observation_space, (spaces.Dict, spaces.Tuple)):
        raise ValueError(f"{algorithm}: {FLATTEN_ADVICE}; got {observation_space}")
    if not isinstance(action_space, spaces.Box):
        raise ValueError(f"{algorithm} needs a continuous action space (gymnasium.spaces.Box), got {action_space}")
    if not np.all(np.isfinite(action_space.low) & np.isfinite(action_space.high)):
        raise ValueError(f"{algorithm} needs a Box action space with finite bounds, got {action_space}")
    if not (isinstance(observation_space, spaces.Box) and len(observation_space.shape) == 1):
        raise ValueError(
            f"{algorithm} needs a flat Box observation space (shape (n,), any n), got {observation_space}: for a Box "
            "of another shape, flatten it with gymnasium.wrappers.FlattenObservation(env)"
        )


def _is_number(value: object) -> bool:
    # a bool is an int to Python, but True is no learning rate
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _is_integer(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def check_learning_rate(name: str, value: float | Schedule, zero: bool = False) -> None:
    """
    Refuse a learning rate (or a schedule's value at the start) that is not a positive finite number.

    :param name: the parameter's name, for the message
    :param value: a float or a schedule of the remaining progress
    :param zero: 0 is allowed too (SB3's rate of a model loaded only to act)
    """
    start = value(1.0) if callable(value) else value
    if not _is_number(start) or not math.isfinite(start) or start < 0 or (start == 0 and not zero):
        allowed = "a float >= 0" if zero else "a positive float"
        raise ValueError(f"{name} must be {allowed} or a schedule returning one, got {value!r}")


def check_positive(name: str, value: float) -> None:
    """
    Refuse a value that is not a positive finite number.

    :param name: the parameter's name, for the message
    :param value: the value
    """
    if not _is_number(value) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")


def check_finite_number(name: str, value: float, low: float = 0.0) -> None:
    """
    Refuse a value that is not a finite number >= ``low``.

    :param name: the parameter's name, for the message
    :param value: the value
    :param low: the smallest value allowed
    """
    if not _is_number(value) or not math.isfinite(value) or value < low:
        raise ValueError(f"{name} must be a finite number >= {low}, got {value!r}")


def check_integer(name: str, value: int, low: int) -> None:
    """
    Refuse a value that is not an integer >= ``low`` (a bool is refused).

    :param name: the parameter's name, for the message
    :param value: the value
    :param low: the smallest value allowed
    """
    if not _is_integer(value) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")


def check_bool(name: str, value: bool) -> None:
    """
    Refuse a value that is not True or False.

    :param name: the parameter's name, for the message
    :param value: the value
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")


def check_range(name: str, value: float, low: float, high: float, *, low_open: bool = False) -> None:
    """
    Refuse a number outside [low, high] (or (low, high] with ``low_open``).

    :param name: the parameter's name, for the message
    :param value: the value
    :param low: the smallest value allowed
    :param high: the largest value allowed
    :param low_open: whether ``low`` itself is refused
    """
    if not _is_number(value) or not (low < value <= high if low_open else low <= value <= high):
        bracket = "(" if low_open else "["
        raise ValueError(f"{name} must be a number in {bracket}{low}, {high}], got {value!r}")


def saved_algorithm(path: str | pathlib.Path | io.BufferedIOBase) -> tuple[str | None, str]:
    """
    Which algorithm saved a model file, read from its ``data`` entry without unpickling anything.

    Files of this package name their algorithm (``_algorithm_name``); older ones are recognised by
    their parameters (``td_lambda``: Forward TD(lambda), ``actor_update``: the CACLA actor).

    :param path: the zip file (``.zip`` may be left out, as for SB3's ``load``) or a file-like object
    :return: the name of the package's algorithm (None for a file of another library), and a
        description of the saver for messages
    """
    if isinstance(path, (str, pathlib.Path)) and not pathlib.Path(path).exists():
        path = pathlib.Path(f"{path}.zip")  # as SB3's load, which adds the suffix
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data")) if "data" in archive.namelist() else {}
    if isinstance(path, io.IOBase):
        path.seek(0)  # SB3's load reads it again
    name = data.get("_algorithm_name")
    policy = data.get("policy_class", {})
    module = policy.get("__module__", "") if isinstance(policy, dict) else ""
    if name is None and module.startswith("sb3_tocla."):
        forward_td, cacla_actor = "td_lambda" in data, "actor_update" in data
        name = {(False, False): "AC", (False, True): "CACLA", (True, False): "FAC", (True, True): "TOCLA"}[
            (forward_td, cacla_actor)
        ]
    if name is not None:
        return name, name
    return None, f"an algorithm of another library (its policy class is from {module or 'an unknown module'})"


def check_saved_by(path: str | pathlib.Path | io.BufferedIOBase, algorithm: str) -> None:
    """
    Refuse a model file that ``algorithm`` did not save, naming the algorithm that did.

    :param path: the zip file or a file-like object
    :param algorithm: the class asked to load it
    """
    name, saver = saved_algorithm(path)
    if name != algorithm:
        advice = f"load it with {name}.load" if name is not None else "load it with the class that saved it"
        raise ValueError(f"{path} was saved by {saver}, not by {algorithm}: {advice}")
