"""The paper's experiments (optimisation, learning runs, report) as commands: see :mod:`sb3_tocla.experiments.cli`."""

from sb3_tocla.experiments.presets import PRESETS, VARIANTS, Preset, get_preset

__all__ = ["PRESETS", "VARIANTS", "Preset", "get_preset"]
