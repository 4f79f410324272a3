"""What a run leaves behind, to compare two runs bit for bit (the compiled step and the Python loop; learn() and a session)."""

import numpy as np
import torch as th


def state(model) -> dict:
    """What a run leaves behind: the parameters, the optimisers' traces, the statistics and the loop's state."""
    out = {f"p/{k}": v.numpy().copy() for k, v in model.policy.state_dict().items()}
    for name in ("actor_optimizer", "critic_optimizer"):
        for i, entry in getattr(model.policy, name).state_dict()["state"].items():
            for key, value in entry.items():
                out[f"{name}/{i}/{key}"] = value.numpy().copy() if isinstance(value, th.Tensor) else value
    out["stats"] = dict(model._train_stats.sums)
    out["counts"] = (model._n_updates, model._n_actor_updates, model.num_timesteps, model._episode_num)
    out["sigma"] = model.exploration_stds.tolist()
    out["pending"] = [(o.tolist(), a.tolist()) for o, a in model._pending[0]]
    out["estimator"] = dict(vars(model._return_estimators[0]))
    out["last_obs"] = np.asarray(model._last_obs).copy()
    if model._reward_scaler is not None:
        out["returns"] = model._reward_scaler.returns.tolist(), float(model._reward_scaler.moments.var)
    return out


def assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], np.ndarray):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        else:
            assert a[key] == b[key], key
