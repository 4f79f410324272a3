"""The updates of :class:`~sb3_tocla.common.learners.ObGDLearner`, hand-written and compiled with numba.

The streaming recipe trains one sample at a time: each update is a forward pass, the gradient of
one output (V(S), u . mu(S) or log pi(A | S) with the entropy term), an eligibility trace and the
overshooting-bounded step of :class:`~sb3_tocla.common.obgd.ObGD`. Autograd, ``nn.Module`` calls
and the optimiser's Python loop cost far more than this arithmetic; these kernels do each of the
learner's calls in one compiled call:

- the forward pass keeps each layer's linear output, its layer normalisation (mean, 1 / std) and
  its activation, from which the backward pass follows;
- the backward pass walks the layers from the top; for each weight it forms the gradient (one
  outer product per sample), folds it into the trace e <- c e + grad y (or takes grad y when there
  is no trace) and sums abs(e) for the bound; once the L1 norm over the whole network is known, the
  step theta <- theta + s delta e is one more pass (without a trace the gradient is formed again
  instead of stored: for one sample ||g h^T||_1 = ||g||_1 ||h||_1).

They read and write the torch tensors in place, through numpy views: the networks' parameters and
the traces in ObGD's state (``state[p]["trace"]``, created as ObGD creates them), so ``predict``,
save/load and autograd see the same model. Arithmetic is float32 as torch's (no fast-math; the
parameter update is a fused multiply-add, as torch's ``add_(t, alpha=...)``), with the sums of the
dot products, of the layer norm's moments and of the L1 norm in another order than torch's (the dot
products and L1 sums as explicit 8-lane vector code, in one fixed order): results agree to float32
rounding, not bit for bit. ``tests/test_fast_mlp.py`` checks them against
:class:`~sb3_tocla.common.learners.ObGDLearner` step by step. A call passes its network's arrays and
settings as one numba struct (a "bundle", built once per batch size), which keeps the cost of a
call's arguments below that of a small network's arithmetic.
"""

from __future__ import annotations

import numba
import numpy as np
from torch import nn

from sb3_tocla.common.jit import JIT, all_finite
from sb3_tocla.common.normalization import CLIP, EPSILON
from sb3_tocla.common.simd import fma32, vabs_sum, vdot, vtrace

__all__ = ["RECIPE_ACTIVATIONS"]


#: activation classes the kernels implement, and their codes
RECIPE_ACTIVATIONS: dict[type[nn.Module], int] = {nn.ReLU: 0, nn.Tanh: 1, nn.LeakyReLU: 2}
# how a layer's weight gradient is formed: folded into a trace (one sample), an outer product
# formed again where needed (one sample, no trace), a sum of outer products (several samples)
_TRACE, _OUTER, _BATCH = 0, 1, 2
# what a step kernel reports
_NO_STEP, _STEPPED, _TRACES_NEED_ONE_SAMPLE, _INVALID_NORMAL = 0, 1, 2, 3
_LOG_SQRT_2PI = float(np.log(np.sqrt(2.0 * np.pi)))
_ENTROPY_CONSTANT = 0.5 + 0.5 * float(np.log(2.0 * np.pi))


@numba.njit(**JIT)
def _features(obs, mode, scale, offset, mean, var, out):  # pragma: no cover - compiled
    """The policy's ``scale_observation``: x * scale + offset in float32, or the running statistics' clipped z-score."""
    clip = CLIP
    for s in range(obs.shape[0]):
        for j in range(obs.shape[1]):
            if mode == 1:
                z = (np.float64(obs[s, j]) - mean[j]) / np.sqrt(var[j] + EPSILON)
                if z > clip:
                    z = clip
                elif z < -clip:
                    z = -clip
                out[s, j] = np.float32(z)
            else:
                out[s, j] = np.float32(obs[s, j]) * scale[j] + offset[j]


@numba.njit(**JIT)
def _activate(x, activation, slope):  # pragma: no cover - compiled
    if activation == 1:
        return np.tanh(x)
    if activation == 2:
        return x if x > 0.0 else x * slope
    return np.float32(0.0) if x < 0.0 else x  # as torch's ReLU: NaN stays NaN


@numba.njit(**JIT)
def _linear(w, b, x, out, n):  # pragma: no cover - compiled
    n_out, n_in = w.shape
    for s in range(n):
        for i in range(n_out):
            out[s, i] = vdot(w[i], x[s], n_in) + b[i]


@numba.njit(**JIT)
def _forward(ws, bs, layer_norm, eps, activation, slope, acts, pres, xhats, stats, n):  # pragma: no cover - compiled
    """
    Fill ``acts`` (``acts[0]``, the features, given) with every layer's output; ``pres`` with the hidden
    layers' linear outputs, ``xhats`` with their normalised values, ``stats`` with their mean and 1 / std.
    """
    n_layers = len(ws)
    for layer in range(n_layers - 1):
        pre = pres[layer]
        xhat = xhats[layer]
        out = acts[layer + 1]
        _linear(ws[layer], bs[layer], acts[layer], pre, n)
        width = pre.shape[1]
        for s in range(n):
            if layer_norm:
                # torch's LayerNorm: mean and biased variance over the layer, in float32 (summed in float64 here)
                m = 0.0
                for i in range(width):
                    m += pre[s, i]
                m /= width
                v = 0.0
                for i in range(width):
                    d = pre[s, i] - m
                    v += d * d
                mean32 = np.float32(m)
                rstd = np.float32(1.0) / np.sqrt(np.float32(v / width) + eps)
                stats[layer, s, 0] = mean32
                stats[layer, s, 1] = rstd
                for i in range(width):
                    xhat[s, i] = (pre[s, i] - mean32) * rstd
                for i in range(width):
                    out[s, i] = _activate(xhat[s, i], activation, slope)
            else:
                for i in range(width):
                    out[s, i] = _activate(pre[s, i], activation, slope)
    _linear(ws[n_layers - 1], bs[n_layers - 1], acts[n_layers - 1], acts[n_layers], n)


@numba.njit(**JIT)
def _propagate(w, g, dh, n, accumulate):  # pragma: no cover - compiled
    """dh (+)= g @ w: the gradient of a layer's input from its output's (axpy rows, fused multiply-adds)."""
    n_out, n_in = w.shape
    for s in range(n):
        if not accumulate:
            for j in range(n_in):
                dh[s, j] = np.float32(0.0)
        for i in range(n_out):
            gi = g[s, i]
            for j in range(n_in):
                dh[s, j] = fma32(gi, w[i, j], dh[s, j])


@numba.njit(**JIT)
def _grad_row(g, h, n, i, row, n_in):  # pragma: no cover - compiled
    """Row i of the weight gradient g^T h over n samples, into row[0]."""
    gi = g[0, i]
    for j in range(n_in):
        row[0, j] = gi * h[0, j]
    for s in range(1, n):
        gi = g[s, i]
        for j in range(n_in):
            row[0, j] = fma32(gi, h[s, j], row[0, j])


@numba.njit(**JIT)
def _bias_grad(g, n, i):  # pragma: no cover - compiled
    total = g[0, i]
    for s in range(1, n):
        total += g[s, i]
    return total


@numba.njit(**JIT)
def _layer_l1(w, g, h, n, mode, ew, eb, decay, row):  # pragma: no cover - compiled
    """
    The L1 norms of one linear layer's weight and bias traces (mode ``_TRACE``: e <- decay e + grad first)
    or gradients (``_OUTER``, ``_BATCH``), each rounded to float32 as torch's ``abs().sum()``.
    """
    n_out, n_in = w.shape
    if mode == _OUTER:
        sum_g = 0.0
        for i in range(n_out):
            sum_g += abs(g[0, i])
        return np.float32(sum_g * vabs_sum(h[0], n_in)), np.float32(sum_g)
    l1_w = 0.0
    l1_b = 0.0
    for i in range(n_out):
        if mode == _TRACE:
            gi = g[0, i]
            l1_w += vtrace(ew[i], h[0], gi, decay, n_in)
            eb[i] = eb[i] * decay + gi
            l1_b += abs(eb[i])
        else:
            _grad_row(g, h, n, i, row, n_in)
            l1_w += vabs_sum(row[0], n_in)
            l1_b += abs(_bias_grad(g, n, i))
    return np.float32(l1_w), np.float32(l1_b)


@numba.njit(**JIT)
def _layer_step(w, b, g, h, n, mode, ew, eb, alpha, row):  # pragma: no cover - compiled
    """theta <- theta + alpha e (ObGD's ``p.add_(trace, alpha=...)``, one rounding) for one linear layer."""
    n_out, n_in = w.shape
    for i in range(n_out):
        if mode == _TRACE:
            for j in range(n_in):
                w[i, j] = fma32(ew[i, j], alpha, w[i, j])
            b[i] = fma32(eb[i], alpha, b[i])
        elif mode == _OUTER:
            gi = g[0, i]
            for j in range(n_in):
                w[i, j] = fma32(gi * h[0, j], alpha, w[i, j])
            b[i] = fma32(gi, alpha, b[i])
        else:
            _grad_row(g, h, n, i, row, n_in)
            for j in range(n_in):
                w[i, j] = fma32(row[0, j], alpha, w[i, j])
            b[i] = fma32(_bias_grad(g, n, i), alpha, b[i])


@numba.njit(**JIT)
def _backward(
    ws, layer_norm, activation, slope, acts, pres, xhats, stats, gs, dh, n, mode, ews, ebs, decay, l1s,
    has_head, head_w, head_g, dh_head,
):  # fmt: skip  # pragma: no cover - compiled
    """
    From ``gs[-1]`` (d y / d the output layer's output), and ``head_g`` for the standard deviation head
    on the last hidden layer: fill ``gs`` (d y / d each layer's linear output), the traces (mode
    ``_TRACE``) and ``l1s`` (the L1 norm of each weight and bias, in parameter order).
    """
    n_layers = len(ws)
    row = dh[:1]
    for layer in range(n_layers - 1, -1, -1):
        w = ws[layer]
        g = gs[layer]
        l1s[2 * layer], l1s[2 * layer + 1] = _layer_l1(w, g, acts[layer], n, mode, ews[layer], ebs[layer], decay, row)
        if layer == 0:
            break
        _propagate(w, g, dh, n, False)
        if has_head and layer == n_layers - 1:
            # autograd sums the two heads' gradients of the last hidden layer
            _propagate(head_w, head_g, dh_head, n, False)
            width = w.shape[1]
            for s in range(n):
                for j in range(width):
                    dh[s, j] += dh_head[s, j]
        below = gs[layer - 1]
        pre = pres[layer - 1]
        xhat = xhats[layer - 1]
        out = acts[layer]
        width = pre.shape[1]
        for s in range(n):
            # through the activation (torch's backward formulas)
            for j in range(width):
                d = dh[s, j]
                if activation == 1:
                    y = out[s, j]
                    d = d * (np.float32(1.0) - y * y)
                elif activation == 2:
                    if not (xhat[s, j] > 0.0) if layer_norm else not (pre[s, j] > 0.0):
                        d = d * slope
                elif out[s, j] <= 0.0:
                    d = np.float32(0.0)
                dh[s, j] = d
            if layer_norm:
                # torch's layer_norm_backward: dx = a dy + b x + c (in float64 here)
                ds = 0.0
                db = 0.0
                for j in range(width):
                    ds += dh[s, j] * np.float64(pre[s, j])
                    db += dh[s, j]
                mean = np.float64(stats[layer - 1, s, 0])
                a = np.float64(stats[layer - 1, s, 1])
                b = (db * mean - ds) * a * a * a / width
                c = -b * mean - db * a / width
                for j in range(width):
                    below[s, j] = np.float32(a * dh[s, j] + b * pre[s, j] + c)
            else:
                for j in range(width):
                    below[s, j] = dh[s, j]


@numba.njit(**JIT)
def _network_step(ws, bs, gs, acts, n, mode, ews, ebs, alpha, row, has_head, head):  # pragma: no cover - compiled
    n_layers = len(ws)
    for layer in range(n_layers):
        _layer_step(ws[layer], bs[layer], gs[layer], acts[layer], n, mode, ews[layer], ebs[layer], alpha, row)
    if has_head:
        head_w, head_b, head_g, head_ew, head_eb = head
        _layer_step(head_w, head_b, head_g, acts[n_layers - 1], n, mode, head_ew, head_eb, alpha, row)


@numba.njit(**JIT)
def _step_size(lr, kappa, error, trace_l1):  # pragma: no cover - compiled
    # step_bounds.obgd_step_size
    bound = lr * kappa * max(abs(error), 1.0) * trace_l1
    return lr / bound if bound > 1.0 else lr


@numba.njit(**JIT)
def _error_scale(errors, n):  # pragma: no cover - compiled
    """max_i |errors_i| (NaN if one is NaN, as numpy's)."""
    scale = 0.0
    for s in range(n):
        e = abs(errors[s])
        if e != e:
            return e
        if e > scale:
            scale = e
    return scale


@numba.njit(**JIT)
def _sum_l1(l1s, count):  # pragma: no cover - compiled
    # ObGD: sum(t.abs().sum() for t in traces), float32 tensors added in parameter order
    total = l1s[0]
    for k in range(1, count):
        total += l1s[k]
    return np.float64(total)


@numba.njit(**JIT)
def _softplus(x):  # pragma: no cover - compiled
    return x if x > 20.0 else np.log1p(np.exp(x))


@numba.njit(**JIT)
def _box(z, squash, low, half_range):  # pragma: no cover - compiled
    u = np.tanh(z) if squash else z
    return low + (u + np.float32(1.0)) * half_range


@numba.njit(**JIT)
def _box_grad(g, z, squash, half_range):  # pragma: no cover - compiled
    # d y / d z from d y / d mu, as autograd: (g * half_range) * (1 - tanh(z)^2)
    g = g * half_range
    if squash:
        t = np.tanh(z)
        g = g * (np.float32(1.0) - t * t)
    return g


@numba.njit(**JIT)
def _means(obs, b):  # pragma: no cover - compiled
    """mu(S) (and sigma(S) with the head), and whether they are all finite."""
    norm_mode, scale, offset, obs_mean, obs_var, ws = b.norm_mode, b.scale, b.offset, b.obs_mean, b.obs_var, b.ws
    bs, layer_norm, eps, activation, slope, acts, pres = b.bs, b.layer_norm, b.eps, b.activation, b.slope, b.acts, b.pres
    xhats, stats, has_head, head_w, head_b, head_z = b.xhats, b.stats, b.has_head, b.head_w, b.head_b, b.head_z
    squash, low, half_range = b.squash, b.low, b.half_range
    n = obs.shape[0]
    _features(obs, norm_mode, scale, offset, obs_mean, obs_var, acts[0])
    _forward(ws, bs, layer_norm, eps, activation, slope, acts, pres, xhats, stats, n)
    z = acts[len(ws)]
    n_act = z.shape[1]
    means = np.empty((n, n_act), dtype=np.float32)
    for s in range(n):
        for k in range(n_act):
            means[s, k] = _box(z[s, k], squash, low[k], half_range[k])
    finite = all_finite(means)
    stds = np.empty((n if has_head else 0, n_act), dtype=np.float32)
    if has_head:
        _linear(head_w, head_b, acts[len(ws) - 1], head_z, n)
        for s in range(n):
            for k in range(n_act):
                stds[s, k] = _softplus(head_z[s, k]) * half_range[k]
        finite = finite and all_finite(stds)
    return means, stds, finite


@numba.njit(**JIT)
def _values(obs, b):  # pragma: no cover - compiled
    """V(S) in float64, and whether it is all finite."""
    norm_mode, scale, offset, obs_mean, obs_var, ws = b.norm_mode, b.scale, b.offset, b.obs_mean, b.obs_var, b.ws
    bs, layer_norm, eps, activation, slope, acts, pres = b.bs, b.layer_norm, b.eps, b.activation, b.slope, b.acts, b.pres
    xhats, stats = b.xhats, b.stats
    n = obs.shape[0]
    _features(obs, norm_mode, scale, offset, obs_mean, obs_var, acts[0])
    _forward(ws, bs, layer_norm, eps, activation, slope, acts, pres, xhats, stats, n)
    z = acts[len(ws)]
    values = np.empty(n, dtype=np.float64)
    for s in range(n):
        values[s] = z[s, 0]
    return values, all_finite(values)


@numba.njit(**JIT)
def _critic_step(obs, targets, decay, lr, kappa, b):  # pragma: no cover - compiled
    """ObGDLearner.critic_step: V(S) before the step, and what happened (``_NO_STEP``, ``_STEPPED``, ...)."""
    ws, bs, layer_norm, activation, slope, acts, pres = b.ws, b.bs, b.layer_norm, b.activation, b.slope, b.acts, b.pres
    xhats, stats, gs, dh, l1s, ews, ebs = b.xhats, b.stats, b.gs, b.dh, b.l1s, b.ews, b.ebs
    n = obs.shape[0]
    values, _ = _values(obs, b)
    errors = targets - values
    error_scale = _error_scale(errors, n)
    if not (np.isfinite(error_scale) and error_scale > 0.0):
        return values, _NO_STEP
    g = gs[len(ws) - 1]
    if n == 1:
        mode = _TRACE if decay > 0.0 else _OUTER
        g[0, 0] = np.float32(1.0)
        error = errors[0]
    elif decay > 0.0:
        return values, _TRACES_NEED_ONE_SAMPLE
    else:
        mode = _BATCH
        for s in range(n):
            g[s, 0] = np.float32(errors[s] / (error_scale * n))
        error = error_scale
    empty = ws[0][:0]
    _backward(ws, layer_norm, activation, slope, acts, pres, xhats, stats, gs, dh, n, mode, ews, ebs,
              np.float32(decay), l1s, False, empty, empty, empty)  # fmt: skip
    size = _step_size(lr, kappa, error, _sum_l1(l1s, 2 * len(ws)))
    _network_step(
        ws, bs, gs, acts, n, mode, ews, ebs, np.float32(size * error), dh[:1], False, (empty, bs[0], empty, empty, bs[0])
    )
    return values, _STEPPED


@numba.njit(**JIT)
def _actor_step(obs, actions, weights, denominator, lr, kappa, b):  # pragma: no cover - compiled
    """ObGDLearner.actor_step (y = u . mu(S), delta = w ||A - mu(S)||): the loss before the step, and what happened."""
    norm_mode, scale, offset, obs_mean, obs_var, ws = b.norm_mode, b.scale, b.offset, b.obs_mean, b.obs_var, b.ws
    bs, layer_norm, eps, activation, slope, acts, pres = b.bs, b.layer_norm, b.eps, b.activation, b.slope, b.acts, b.pres
    xhats, stats, gs, dh, l1s, squash, low, half_range = b.xhats, b.stats, b.gs, b.dh, b.l1s, b.squash, b.low, b.half_range
    n = obs.shape[0]
    _features(obs, norm_mode, scale, offset, obs_mean, obs_var, acts[0])
    _forward(ws, bs, layer_norm, eps, activation, slope, acts, pres, xhats, stats, n)
    n_layers = len(ws)
    z = acts[n_layers]
    g = gs[n_layers - 1]
    n_act = z.shape[1]
    differences = np.empty((n, n_act), dtype=np.float32)
    distances = np.empty(n, dtype=np.float32)
    loss32 = np.float32(0.0)
    for s in range(n):
        squares = 0.0
        for k in range(n_act):
            d = actions[s, k] - _box(z[s, k], squash, low[k], half_range[k])
            differences[s, k] = d
            squares += np.float64(d) * d
        distance = np.float32(np.sqrt(squares))
        distances[s] = distance
        loss32 += np.float32(weights[s]) * np.float32(0.5) * (distance * distance)
    loss = np.float64(loss32) / denominator
    if not np.isfinite(loss):
        return loss, _NO_STEP
    errors = np.zeros(n, dtype=np.float64)
    n_kept = 0
    for s in range(n):
        if distances[s] > 0.0:
            errors[s] = weights[s] * np.float64(distances[s])
            n_kept += 1
    if n_kept == 0:
        return loss, _NO_STEP
    error_scale = _error_scale(errors, n)
    if not (np.isfinite(error_scale) and error_scale > 0.0):
        return loss, _NO_STEP
    single = n_kept == 1 and denominator == 1.0
    error = error_scale
    for s in range(n):
        kept = distances[s] > 0.0
        if single and kept:
            error = errors[s]
        w = np.float32(1.0) if single else np.float32(errors[s] / (error_scale * denominator))
        for k in range(n_act):
            # d (w u . mu) / d mu = w u, u = (A - mu) / ||A - mu||; rows at distance 0 take no part
            gm = w * (differences[s, k] / distances[s]) if kept else np.float32(0.0)
            g[s, k] = _box_grad(gm, z[s, k], squash, half_range[k])
    mode = _OUTER if n == 1 else _BATCH
    empty = ws[0][:0]
    _backward(ws, layer_norm, activation, slope, acts, pres, xhats, stats, gs, dh, n, mode, ws, bs,
              np.float32(0.0), l1s, False, empty, empty, empty)  # fmt: skip
    size = _step_size(lr, kappa, error, _sum_l1(l1s, 2 * n_layers))
    _network_step(
        ws, bs, gs, acts, n, mode, ws, bs, np.float32(size * error), dh[:1], False, (empty, bs[0], empty, empty, bs[0])
    )
    return loss, _STEPPED


@numba.njit(**JIT)
def _score_step(
    obs, actions, advantages, scheduled_stds, entropy_coef, denominator, decay, lr, kappa, b
):  # pragma: no cover - compiled
    """
    ObGDLearner.score_step (y = log pi(A | S) + entropy_coef sign(delta) H(pi(. | S)), delta = the
    advantage): the loss before the step, and what happened.
    """
    norm_mode, scale, offset, obs_mean, obs_var, ws = b.norm_mode, b.scale, b.offset, b.obs_mean, b.obs_var, b.ws
    bs, layer_norm, eps, activation, slope, acts, pres = b.bs, b.layer_norm, b.eps, b.activation, b.slope, b.acts, b.pres
    xhats, stats, gs, dh, l1s, has_head, head_w = b.xhats, b.stats, b.gs, b.dh, b.l1s, b.has_head, b.head_w
    head_b, head_z, head_g, dh_head, head_ew, head_eb = b.head_b, b.head_z, b.head_g, b.dh_head, b.head_ew, b.head_eb
    squash, low, half_range, ews, ebs = b.squash, b.low, b.half_range, b.ews, b.ebs
    n = obs.shape[0]
    _features(obs, norm_mode, scale, offset, obs_mean, obs_var, acts[0])
    _forward(ws, bs, layer_norm, eps, activation, slope, acts, pres, xhats, stats, n)
    n_layers = len(ws)
    z = acts[n_layers]
    n_act = z.shape[1]
    if has_head:
        _linear(head_w, head_b, acts[n_layers - 1], head_z, n)
    with_entropy = has_head and entropy_coef != 0.0
    coef32 = np.float32(entropy_coef)
    log_sqrt_2pi = np.float32(_LOG_SQRT_2PI)
    entropy_constant = np.float32(_ENTROPY_CONSTANT)
    means = np.empty((n, n_act), dtype=np.float32)
    stds = np.empty((n, n_act), dtype=np.float32)
    loss32 = np.float32(0.0)
    for s in range(n):
        log_prob = np.float32(0.0)
        entropy = np.float32(0.0)
        for k in range(n_act):
            mu = _box(z[s, k], squash, low[k], half_range[k])
            std = _softplus(head_z[s, k]) * half_range[k] if has_head else np.float32(scheduled_stds[s])
            a = actions[s, k]
            if mu != mu or not (std > 0.0) or a != a:
                return np.nan, _INVALID_NORMAL  # what torch.distributions.Normal refuses
            means[s, k] = mu
            stds[s, k] = std
            # torch's Normal.log_prob and entropy, operation by operation
            d = a - mu
            log_std = np.log(std)
            log_prob += (-(d * d) / (np.float32(2.0) * (std * std)) - log_std) - log_sqrt_2pi
            entropy += entropy_constant + log_std
        output = log_prob
        if with_entropy:
            output = output + (coef32 * np.float32(np.sign(advantages[s]))) * entropy
        loss32 += np.float32(advantages[s]) * output
    loss = np.float64(-loss32) / denominator
    if not np.isfinite(loss):
        return loss, _NO_STEP
    error_scale = _error_scale(advantages, n)
    if not (np.isfinite(error_scale) and error_scale > 0.0):
        return loss, _NO_STEP
    single = n == 1 and denominator == 1.0
    if not single and decay > 0.0:
        return loss, _TRACES_NEED_ONE_SAMPLE
    error = advantages[0] if single else error_scale
    g = gs[n_layers - 1]
    for s in range(n):
        w = np.float32(1.0) if single else np.float32(advantages[s] / (error_scale * denominator))
        entropy_weight = w * (coef32 * np.float32(np.sign(advantages[s])))
        for k in range(n_act):
            mu = means[s, k]
            std = stds[s, k]
            d = actions[s, k] - mu
            two_var = np.float32(2.0) * (std * std)
            # d log N / d mu = (w / (2 var)) (2 d), as autograd forms it
            g[s, k] = _box_grad((w / two_var) * (np.float32(2.0) * d), z[s, k], squash, half_range[k])
            if has_head:
                # d / d sigma: the entropy's w' / sigma, the log's -w / sigma, the variance's (w q / (2 var)) 4 sigma
                q = -(d * d) / two_var
                grad_std = entropy_weight / std if with_entropy else np.float32(0.0)
                grad_std = grad_std + (-w) / std
                grad_std = grad_std + (-w * (q / two_var)) * np.float32(2.0) * (np.float32(2.0) * std)
                grad_sp = grad_std * half_range[k]
                x = head_z[s, k]
                if not (x > 20.0):
                    e = np.exp(x)
                    grad_sp = grad_sp * e / (e + np.float32(1.0))
                head_g[s, k] = grad_sp
    mode = _BATCH if n > 1 else (_TRACE if decay > 0.0 else _OUTER)
    decay32 = np.float32(decay)
    n_l1 = 2 * n_layers
    if has_head:
        l1s[n_l1], l1s[n_l1 + 1] = _layer_l1(head_w, head_g, acts[n_layers - 1], n, mode, head_ew, head_eb, decay32, dh[:1])
        n_l1 += 2
    _backward(ws, layer_norm, activation, slope, acts, pres, xhats, stats, gs, dh, n, mode, ews, ebs, decay32, l1s,
              has_head, head_w, head_g, dh_head)  # fmt: skip
    size = _step_size(lr, kappa, error, _sum_l1(l1s, n_l1))
    _network_step(ws, bs, gs, acts, n, mode, ews, ebs, np.float32(size * error), dh[:1], has_head,
                  (head_w, head_b, head_g, head_ew, head_eb))  # fmt: skip
    return loss, _STEPPED
