"""TOCLA with its defaults (the paper's Table III values) solves MountainCarContinuous-v0."""

import numpy as np
import pytest
from stable_baselines3.common.callbacks import StopTrainingOnMaxEpisodes

from sb3_tocla import TOCLA


@pytest.mark.slow
def test_tocla_defaults_solve_mountain_car():
    """
    A reaching episode scores about 90 and a failing one about -50; any 10 consecutive episodes above
    80 need the goal reached in nearly all of them. With the defaults (time limits as terminal) seed 3
    scored 6, 86 and 88 per block of 10 episodes (results/paper-terminal, run 3); 17 of the 20 seeds
    there pass this test's bar within 30 episodes.
    """
    model = TOCLA("MlpPolicy", "MountainCarContinuous-v0", seed=3)
    model.learn(30 * 999, callback=StopTrainingOnMaxEpisodes(max_episodes=30))
    returns = np.array(model.get_env().envs[0].get_episode_rewards())
    assert len(returns) == 30
    best_window = np.convolve(returns, np.ones(10) / 10, mode="valid").max()
    assert best_window > 80, f"best 10-episode mean {best_window:.1f}; returns {np.round(returns, 1).tolist()}"
