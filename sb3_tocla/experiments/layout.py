"""Where an experiment keeps its data, and the check that a folder holds this experiment and no other.

An experiment's folder::

    experiment.json                        the preset, env and variant every subcommand must agree with
    optimise/<ALGO>/run_<i>/checkpoint.jsonl, result.json
    learn/settings.json                    the hyper-parameters and seeds of the learning runs
    learn/<ALGO>/run_<k>.csv               episode, return, length, wall_time (one file per finished run)
    report/                                tables (Markdown) and figures (PNG)
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

__all__ = ["ExperimentMismatchError", "check_experiment", "learn_run_path", "optimise_run_dir", "write_json_atomic"]


class ExperimentMismatchError(ValueError):
    """The output folder holds the data of an experiment with other settings."""


def write_json_atomic(path: Path, value: Any) -> None:
    """
    Write JSON so that a crash leaves either the old file or the new one, never half of one.

    :param path: the file
    :param value: what to write
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(value, indent=1))
    os.replace(tmp, path)


def check_experiment(output: Path, identity: dict[str, Any], create: bool) -> None:
    """
    Check that ``output`` holds this experiment's data (or nothing), and record it there.

    :param output: the experiment's folder
    :param identity: what defines the experiment (preset, env, variant, ...), JSON-serialisable
    :param create: write ``experiment.json`` when the folder has none (False: a folder with no
        experiment is accepted as is, for ``report``)
    :raises ExperimentMismatchError: when the folder holds another experiment's data, or data with
        no ``experiment.json``
    """
    manifest = output / "experiment.json"
    identity = json.loads(json.dumps(identity))
    if manifest.exists():
        existing = json.loads(manifest.read_text())
        if existing != identity:
            differing = sorted(k for k in set(existing) | set(identity) if existing.get(k) != identity.get(k))
            details = ", ".join(f"{k}: {existing.get(k)!r} there, {identity.get(k)!r} here" for k in differing)
            raise ExperimentMismatchError(
                f"{output} holds the data of another experiment ({details}); choose another --output, "
                "or the same settings to go on with it"
            )
        return
    if output.exists() and any(output.iterdir()):
        raise ExperimentMismatchError(
            f"{output} is not empty and holds no experiment.json: it is not an experiment folder; choose another --output"
        )
    if create:
        write_json_atomic(manifest, identity)


def optimise_run_dir(output: Path, algo: str, run: int) -> Path:
    """The folder of optimisation run ``run`` (from 0) of ``algo``."""
    return output / "optimise" / algo / f"run_{run:02d}"


def learn_run_path(output: Path, algo: str, run: int) -> Path:
    """The CSV file of learning run ``run`` (from 0) of ``algo``."""
    return output / "learn" / algo / f"run_{run:02d}.csv"
