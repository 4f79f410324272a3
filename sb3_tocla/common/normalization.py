"""Running statistics of observations and returns, with the arithmetic of SB3's ``VecNormalize``.

The streaming recipe normalises each observation dimension by a running mean and variance, and
scales rewards by the running standard deviation of the discounted return
z <- gamma z (1 - done) + r (no mean is subtracted from rewards). ``VecNormalize(norm_obs=True,
norm_reward=True)`` does exactly this; these classes do the same computations in the same order, so
that a model carrying its own statistics sees the numbers a ``VecNormalize`` would give it (a test
compares them step by step), and saves them with the model.

The online loop updates them at every step, mostly with one env: a batch of one sample is merged by
a compiled kernel (numpy's small-array calls cost far more than this arithmetic), with the same
operations in the same order as numpy's, so the results are the same bit for bit.
"""

from __future__ import annotations

import numba
import numpy as np

from sb3_tocla.common.jit import JIT

__all__ = ["CLIP", "EPSILON", "ReturnScaler", "RunningMoments"]

#: VecNormalize's defaults: the variance's epsilon, and the clip of normalised observations and rewards
EPSILON = 1e-8
CLIP = 10.0


class RunningMoments:
    """
    Mean and variance of a stream of batches (the parallel update of Chan et al.), starting from mean
    0, variance 1 and a count of 1e-4, as SB3's ``RunningMeanStd``.

    The arrays are updated in place, so that they may be views of a model's saved tensors.

    :param shape: the shape of one sample
    :param arrays: ``(mean, var, count)`` to update in place (float64, count of shape ()) instead of new ones
    """

    def __init__(self, shape: tuple[int, ...] = (), arrays: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
        if arrays is None:
            arrays = (np.zeros(shape, np.float64), np.ones(shape, np.float64), np.array(1e-4))
        self.mean, self.var, self.count = arrays

    def update(self, batch: np.ndarray) -> None:
        """
        Merge a batch of samples (first axis) into the moments.

        :param batch: the samples, shape ``(n, *shape)``
        """
        if batch.shape[0] == 1 and self.mean.flags.c_contiguous and self.var.flags.c_contiguous:
            # one sample: its mean is itself and its variance 0 (finite samples: the loop refuses others)
            _merge_one(self.mean.reshape(-1), self.var.reshape(-1), self.count.reshape(1), batch.reshape(-1))
            return
        batch_mean = np.mean(batch, axis=0)
        batch_var = np.var(batch, axis=0)
        batch_count = batch.shape[0]
        count = float(self.count)
        delta = batch_mean - self.mean
        total = count + batch_count
        self.mean[...] = self.mean + delta * batch_count / total
        m_2 = self.var * count + batch_var * batch_count + np.square(delta) * count * batch_count / total
        self.var[...] = m_2 / total
        self.count[...] = total

    def normalize(self, x: np.ndarray) -> np.ndarray:
        """
        (x - mean) / sqrt(var + 1e-8), clipped to +-10.

        :param x: samples, shape ``(..., *shape)``
        :return: the normalised samples, float64
        """
        return np.clip((x - self.mean) / np.sqrt(self.var + EPSILON), -CLIP, CLIP)


class ReturnScaler:
    """
    Reward scaling by the running standard deviation of each env's discounted return.

    Each step: z <- gamma z + r, the return moments take the batch of z, the reward becomes
    clip(r / sqrt(var + 1e-8), +-10), and z is reset to 0 where the episode ended.

    :param n_envs: the number of envs
    :param gamma: the discount of the return
    """

    def __init__(self, n_envs: int, gamma: float) -> None:
        self.gamma = gamma
        self.moments = RunningMoments()
        self.returns = np.zeros(n_envs)

    def reset(self, n_envs: int) -> None:
        """
        Start new episodes (the moments are kept).

        :param n_envs: the number of envs
        """
        self.returns = np.zeros(n_envs)

    def scale(self, rewards: np.ndarray, dones: np.ndarray, update: bool = True) -> np.ndarray:
        """
        The scaled rewards of one step of every env.

        :param rewards: the rewards, shape (n_envs,)
        :param dones: where an episode ended with this step, shape (n_envs,)
        :param update: update the return and its moments (False: frozen, as for evaluation)
        :return: the scaled rewards, float32 (as VecNormalize returns them)
        """
        if update and len(rewards) == 1:
            scaled = np.empty(1, np.float32)
            moments = self.moments
            _scale_one(
                self.returns,
                moments.mean.reshape(1),
                moments.var.reshape(1),
                moments.count.reshape(1),
                float(rewards[0]),
                bool(dones[0]),
                self.gamma,
                scaled,
            )
            return scaled
        if update:
            self.returns = self.returns * self.gamma + rewards
            self.moments.update(self.returns)
        scaled = np.clip(rewards / np.sqrt(self.moments.var + EPSILON), -CLIP, CLIP).astype(np.float32)
        self.returns[dones] = 0
        return scaled


# numpy's operations, in numpy's order: for one sample batch_mean = x, batch_var = 0, batch_count = 1


@numba.njit(**JIT)
def _merge_one(mean, var, count, x):  # pragma: no cover - compiled
    """RunningMoments.update on a batch of one sample x (flat views of the arrays)."""
    n = count[0]
    total = n + 1
    for j in range(mean.shape[0]):
        delta = x[j] - mean[j]
        m_2 = var[j] * n + 0.0 + delta * delta * n * 1 / total
        mean[j] = mean[j] + delta * 1 / total
        var[j] = m_2 / total
    count[0] = total


@numba.njit(**JIT)
def _scale_one(returns, mean, var, count, reward, done, gamma, out):  # pragma: no cover - compiled
    """ReturnScaler.scale for one env: z <- gamma z + r, the moments take z, r / sqrt(var + eps) clipped."""
    returns[0] = returns[0] * gamma + reward
    _merge_one(mean, var, count, returns)
    scaled = reward / np.sqrt(var[0] + EPSILON)
    out[0] = min(max(scaled, -CLIP), CLIP)
    if done:
        returns[0] = 0.0
