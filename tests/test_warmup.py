"""``python -m sb3_tocla.warmup``: after it, a first learn() of the same settings on another task compiles nothing."""

import os
import subprocess
import sys

import pytest

from sb3_tocla.warmup import warm_up

# a fresh process on the warmed cache: a model of the warmed settings on another task, with 1 env and 2
FIRST_LEARN = """
import torch
torch.set_num_threads(1)
from stable_baselines3.common.env_util import make_vec_env
from sb3_tocla import TOCLA
from sb3_tocla.warmup import compilations
for n_envs in (1, 2):
    TOCLA("MlpPolicy", make_vec_env("MountainCarContinuous-v0", n_envs=n_envs, seed=1), seed=1).learn(300)
print(compilations())
"""


def test_after_the_warm_up_a_first_learn_compiles_nothing(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "OMP_NUM_THREADS": "1"}
    warm = [sys.executable, "-m", "sb3_tocla.warmup", "--algos", "TOCLA", "--settings", "paper", "--quiet"]
    done = subprocess.run(warm, env=env, capture_output=True, text=True, check=True)
    summary = done.stdout.strip().splitlines()[-1]
    assert summary.startswith("warm-up: 2 configurations, ")
    compiled = int(summary.split(", ")[1].split()[0])
    assert compiled > 0  # the cache was empty: the count sees the compilations

    done = subprocess.run([sys.executable, "-c", FIRST_LEARN], env=env, capture_output=True, text=True, check=True)
    assert done.stdout.strip().splitlines()[-1] == "0"


@pytest.mark.parametrize(
    "kwargs, name", [(dict(algos=["PPO"]), "algos"), (dict(settings=["fast"]), "settings")], ids=["algos", "settings"]
)
def test_unknown_algorithms_and_settings_are_refused_by_name(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name} must be among \[.*\], got \['"):
        warm_up(**kwargs, verbose=0)
