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


@pytest.mark.parametrize("td0_algo, forward_algo", [(ALGOS[0], ALGOS[2]), (ALGOS[1], ALGOS[3])])
def test_forward_td_with_lambda_zero_is_td0(td0_algo, forward_algo):
    """FAC with lambda = 0 is AC and TOCLA with lambda = 0 is CACLA, update for update."""
    lrs = dict(actor_learning_rate=1e-3, critic_learning_rate=2e-3)
    a = td0_algo("MlpPolicy", MoveToTarget(), seed=5, policy_kwargs=SMALL_NET, **lrs)
    b = forward_algo("MlpPolicy", MoveToTarget(), td_lambda=0.0, seed=5, policy_kwargs=SMALL_NET, **lrs)
    assert b.return_horizon == 1
    a.learn(300)
    b.learn(300)
    assert a._n_updates == b._n_updates == 300
    pa = th.cat([p.detach().flatten() for p in a.policy.parameters()])
    pb = th.cat([p.detach().flatten() for p in b.policy.parameters()])
    assert th.equal(pa, pb)
