"""The same seed gives the same learning run; another seed another one."""

import numpy as np
import pytest
import torch as th
from conftest import ALGOS, SMALL_NET, MoveToTarget


def run(algo, seed):
    model = algo("MlpPolicy", MoveToTarget(), seed=seed, policy_kwargs=SMALL_NET)
    model.learn(300)
    rewards = model.get_env().envs[0].get_episode_rewards()
    return th.cat([p.detach().flatten() for p in model.policy.parameters()]), rewards


@pytest.mark.parametrize("algo", ALGOS)
def test_same_seed_same_result(algo):
    (p1, r1), (p2, r2), (p3, _) = run(algo, 3), run(algo, 3), run(algo, 4)
    assert th.equal(p1, p2)
    np.testing.assert_array_equal(r1, r2)
    assert not th.equal(p1, p3)
