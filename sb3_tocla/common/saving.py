"""How an online actor-critic model is saved and loaded: SB3's zip file, with the checks of this package.

A part of :class:`~sb3_tocla.common.online.OnlineActorCritic`: ``load()`` refuses a file another
algorithm saved and sets the optimisers' rates from the (new) schedules; ``save()`` during
``learn()`` first writes the compiled step's state back to the model's Python objects.
"""

from __future__ import annotations

import io
import pathlib
from collections.abc import Iterable
from typing import Any, TypeVar

import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.type_aliases import GymEnv

from sb3_tocla.common.checks import check_learning_rate, check_saved_by

__all__ = ["Saving"]

SelfSaving = TypeVar("SelfSaving", bound="Saving")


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


class Saving(BaseAlgorithm):
    """Saving and loading (see the module's docstring); the model's engine, if any, is in ``_engine``."""

    _engine: Any

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.actor_optimizer", "policy.critic_optimizer"], []

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfSaving],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfSaving:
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

    def _excluded_save_params(self) -> list[str]:
        # the learner holds (views of) the policy's tensors: made again by learn()
        return [*super()._excluded_save_params(), "_learner", "_settings", "_engine", "_step_state", "_live_session"]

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
        if self._engine is not None:
            self._engine.sync()
        super().save(path, exclude, include)
