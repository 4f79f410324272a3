"""The time-limit study's script: its figures from suite folders side by side."""

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest
from test_suite_report import _fake_run

from sb3_tocla.zoo.suite_report import normalised

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "time_limits_study.py"
_SPEC = importlib.util.spec_from_file_location("time_limits_study", _PATH)
study = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(study)


def test_cut_share_counts_the_episodes_of_the_time_limits_length_within_the_budget():
    # episodes of 200, 100, 200 steps within 600 steps, then one past the budget
    assert study.cut_share(np.array([200, 300, 500, 700]), 600, 200) == pytest.approx(2 / 3)
    assert study.cut_share(np.array([50, 100]), 600, 200) == 0.0
    assert math.isnan(study.cut_share(np.array([700]), 600, 200))


def test_the_study_pairs_the_folders_seed_by_seed(tmp_path, capsys):
    finals = {"terminal": {0: 3000.0, 1: 1000.0}, "bootstrapped": {0: 2000.0}}  # seed 1 only in the baseline
    for name, by_seed in finals.items():
        for seed, final in by_seed.items():
            _fake_run(tmp_path / name / "HalfCheetah-v5", "HalfCheetah-v5", "tocla", seed, final)
    output = tmp_path / "study.json"
    folders = [str(tmp_path / "terminal"), str(tmp_path / "bootstrapped")]
    study.main(["--folders", *folders, "--names", "terminal", "bootstrapped", "--algos", "tocla", "--output", str(output)])
    figures = json.loads(output.read_text())["tasks"]["HalfCheetah-v5"]["tocla"]
    assert figures["seeds"] == [0]  # the seed both folders have
    assert figures["final"] == [3000.0, 2000.0]
    # the fake run's 20 evaluations go from final / 2 to final: the last quarter is the last 5 of them
    assert figures["last_quarter"] == pytest.approx([np.linspace(f / 2, f, 20)[-5:].mean() for f in (3000, 2000)])
    # the fake Monitor file has four episodes of a quarter of the budget each: all longer than the limit
    assert figures["episodes_cut"] == [1.0, 1.0]
    summary = json.loads(output.read_text())
    assert summary["mean_normalised_last_quarter"]["tocla"]["bootstrapped"] == pytest.approx(
        normalised(figures["last_quarter"][1], "HalfCheetah-v5")
    )
    assert summary["tasks_above_baseline"]["tocla"]["bootstrapped"] == []
    assert "| HalfCheetah-v5 | tocla | 3,000" in capsys.readouterr().out


def test_the_study_wants_one_name_per_folder(tmp_path, capsys):
    with pytest.raises(SystemExit):
        study.main(["--folders", str(tmp_path), str(tmp_path), "--names", "only one"])
    assert "one per folder (2), got 1" in capsys.readouterr().err
