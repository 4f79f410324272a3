"""What gega's arguments may be: one definition of a number, an integer and a flag, numpy's included."""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

__all__ = ["check_flag", "check_integer", "check_real", "is_integer", "is_real"]


def is_real(value: Any) -> bool:
    """Whether ``value`` is a real number: an int or a float (numpy's too), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def is_integer(value: Any) -> bool:
    """Whether ``value`` is an integer: Python's or numpy's (``np.int64``...), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def check_integer(name: str, value: Any, minimum: int, allowed: str | None = None) -> int:
    """
    An integer argument as a Python int.

    :param name: the parameter's name, for the message
    :param value: what was passed
    :param minimum: the smallest value allowed
    :param allowed: what the message says is allowed (default: "an integer >= ``minimum``")
    :return: ``value`` as an int
    :raises ValueError: if it is not an integer (a bool, a float such as 4.0 and a string are not) or is below ``minimum``
    """
    if not is_integer(value) or value < minimum:
        raise ValueError(f"{name} must be {allowed or f'an integer >= {minimum}'}, got {value!r}")
    return int(value)


def check_real(name: str, value: Any, allowed: str = "a number", finite: bool = False) -> float | int:
    """
    A real-number argument as a Python int or float (numpy's converted, so that it goes to JSON as it is).

    :param name: the parameter's name, for the message
    :param value: what was passed
    :param allowed: what the message says is allowed
    :param finite: refuse NaN and +-inf too
    :return: ``value`` as a Python number
    :raises ValueError: if it is not a real number (a bool and a string are not), or with ``finite`` not a finite one
    """
    if not is_real(value) or (finite and not math.isfinite(value)):
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    return value.item() if isinstance(value, np.generic) else value


def check_flag(name: str, value: Any) -> bool:
    """
    A yes/no argument as a bool: only True or False (numpy's ``np.True_`` and ``np.False_`` too), since
    anything else would be read by its truth value (``"no"`` is true).

    :param name: the parameter's name, for the message
    :param value: what was passed
    :return: ``value`` as a bool
    :raises ValueError: for anything else
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r} ({type(value).__name__})")
    return bool(value)
