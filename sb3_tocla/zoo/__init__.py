"""
The RL Baselines3 Zoo for AC, CACLA, FAC, TOCLA and StreamAC.

``python -m sb3_tocla.zoo SCRIPT ARGS`` runs the Zoo's own scripts (``train``, ``enjoy``,
``plot_train``, ``plot_from_file``, ``all_plots``) with our five algorithms registered as
``--algo ac``, ``cacla``, ``fac``, ``tocla`` and ``stream_ac``, next to the Zoo's own. For our
algorithms ``train`` reads the hyper-parameter files shipped in ``sb3_tocla/zoo/hyperparams/``
unless ``--conf-file`` names another, and the Zoo's Optuna search (``-optimize``) samples the four
paper algorithms' learning rates (and lambda) in the paper's ranges, and StreamAC's ObGD step sizes
(log-uniform in [0.01, 1]) and lambda.

Needs the ``zoo`` extra: ``pip install sb3-tocla[zoo]``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

from sb3_tocla import registry
from sb3_tocla.stream_ac import StreamAC
from sb3_tocla.tuning.search_spaces import paper_genes

__all__ = ["ALGORITHMS", "SCRIPTS", "STREAM_AC_SPACE", "hyperparams_file", "main", "register", "sample_params"]

#: our algorithms by the name the Zoo's ``--algo`` takes: the paper's four
#: (:data:`sb3_tocla.registry.ALGORITHMS`), then StreamAC
ALGORITHMS = {**{spec.zoo_name: spec.algorithm_class for spec in registry.ALGORITHMS.values()}, "stream_ac": StreamAC}

#: StreamAC's search space for the Zoo's Optuna sampler: ObGD's step sizes and lambda
STREAM_AC_SPACE = {
    "actor_learning_rate": (0.01, 1.0, True),
    "critic_learning_rate": (0.01, 1.0, True),
    "td_lambda": (0.0, 1.0, False),
}

#: the Zoo's scripts that ``main`` runs
SCRIPTS = ("train", "enjoy", "plot_train", "plot_from_file", "all_plots")

_HYPERPARAMS = Path(__file__).parent / "hyperparams"


def hyperparams_file(algo: str) -> Path:
    """
    The hyper-parameter file shipped for one of our algorithms, in the Zoo's format.

    :param algo: the Zoo name of one of our algorithms (a key of :data:`ALGORITHMS`)
    :return: the path of its YAML file
    """
    if algo not in ALGORITHMS:
        raise ValueError(f"algo must be one of {sorted(ALGORITHMS)}, got {algo!r}")
    return _HYPERPARAMS / f"{algo}.yml"


def sample_params(algo: str, trial: Any, n_actions: int, n_envs: int, additional_args: dict[str, Any]) -> dict[str, Any]:
    """
    The Zoo's Optuna sampler for one of our algorithms: the actor and critic learning rates,
    log-uniform in the paper's [1e-6, 1e-1], and for FAC and TOCLA lambda, uniform in [0, 1]; the
    same search space as GEGA's (:func:`sb3_tocla.tuning.search_spaces.paper_genes`). For StreamAC,
    :data:`STREAM_AC_SPACE`: ObGD's step sizes log-uniform in [0.01, 1], lambda uniform in [0, 1].

    :param algo: the Zoo name of one of our algorithms (a key of :data:`ALGORITHMS`)
    :param trial: the Optuna trial
    :param n_actions: the action dimension (unused: the Zoo passes it to every sampler)
    :param n_envs: the number of environments (unused)
    :param additional_args: the Zoo's extra arguments (unused)
    :return: the sampled constructor arguments
    """
    params: dict[str, Any] = {}
    if algo == "stream_ac":
        for name, (low, high, log) in STREAM_AC_SPACE.items():
            params[name] = trial.suggest_float(name, low, high, log=log)
        return params
    for gene in paper_genes(algo.upper()):
        params[gene.name] = trial.suggest_float(gene.name, gene.low, gene.high, log=gene.mutation == "log")
    return params


def _identity(params: dict[str, Any]) -> dict[str, Any]:
    # the Zoo converts a stored trial's parameters into constructor arguments: ours are already those
    return dict(params)


def register() -> None:
    """
    Add our algorithms (:data:`ALGORITHMS`) to the Zoo's algorithms (``rl_zoo3.ALGOS``) and its Optuna
    samplers, so that the Zoo's scripts accept ``--algo ac|cacla|fac|tocla|stream_ac``. Calling it again changes nothing.
    """
    try:
        import rl_zoo3.hyperparams_opt as zoo_opt
        import rl_zoo3.utils as zoo_utils
    except ImportError as error:  # pragma: no cover - depends on the installed extras
        raise ImportError("the Zoo integration needs the zoo extra: pip install 'sb3-tocla[zoo]'") from error
    for name, algo_class in ALGORITHMS.items():
        zoo_utils.ALGOS[name] = algo_class
        zoo_opt.HYPERPARAMS_SAMPLER[name] = partial(sample_params, name)
        zoo_opt.HYPERPARAMS_CONVERTER[name] = _identity


def _option_value(args: Sequence[str], *names: str) -> str | None:
    # the value of an argparse option given as "--name value" or "--name=value" (the last one wins)
    value = None
    for i, arg in enumerate(args):
        for name in names:
            if arg == name and i + 1 < len(args):
                value = args[i + 1]
            elif arg.startswith(name + "="):
                value = arg[len(name) + 1 :]
    return value


def _train_args(args: list[str]) -> list[str]:
    # our algorithms read our hyper-parameter files unless the command names one
    algo = _option_value(args, "--algo")
    if algo in ALGORITHMS and _option_value(args, "-conf", "--conf-file") is None:
        return [*args, "--conf-file", str(hyperparams_file(algo))]
    return args


def _scripts() -> dict[str, Callable[[], None]]:
    from rl_zoo3.enjoy import enjoy
    from rl_zoo3.plots import all_plots, plot_from_file, plot_train
    from rl_zoo3.train import train

    return {"train": train, "enjoy": enjoy, "plot_train": plot_train, "plot_from_file": plot_from_file, "all_plots": all_plots}


def main(argv: Sequence[str] | None = None) -> None:
    """
    Run one of the Zoo's scripts with our algorithms registered:
    ``python -m sb3_tocla.zoo train --algo tocla --env MountainCarContinuous-v0``.

    :param argv: the script's name followed by its arguments (default: ``sys.argv[1:]``)
    """
    args = list(sys.argv[1:] if argv is None else argv)
    usage = f"usage: python -m sb3_tocla.zoo {{{','.join(SCRIPTS)}}} [ARGS]  (each script's --help lists its arguments)"
    if not args or args[0] in ("-h", "--help"):
        print(usage)
        return
    script, rest = args[0], args[1:]
    if script not in SCRIPTS:
        raise SystemExit(f"unknown script {script!r}: choose one of {', '.join(SCRIPTS)}\n{usage}")
    register()
    if script == "train":
        rest = _train_args(rest)
    # the Zoo's scripts parse sys.argv themselves: hand it over, then put it back
    saved_argv = sys.argv
    sys.argv = [f"sb3_tocla.zoo {script}", *rest]
    try:
        _scripts()[script]()
    finally:
        sys.argv = saved_argv
