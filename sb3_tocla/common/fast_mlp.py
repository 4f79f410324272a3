"""Hand-written forward, backward and Adam step of the policy's MLPs, compiled with numba.

An online update works on one state (or one per env): each weight gradient is then a sum of a few
outer products, and autograd, ``nn.Module`` calls and ``torch.optim.Adam`` cost far more in
per-call overhead than the arithmetic itself. These kernels do the whole critic or actor step in
one compiled call:

- the forward pass keeps each layer's output (its activation's derivative follows from it);
- the backward pass walks the layers from the top, and for each weight row forms the gradient row
  from the outer products, propagates the error through the row's old weights, and applies Adam to
  the row at once, so every weight, moment and gradient is touched once per step.

They read and write the torch tensors of the policy in place, through numpy views: the networks'
parameters and ``torch.optim.Adam``'s own state (``exp_avg``, ``exp_avg_sq``, ``step``), so
``predict``, save/load and a switch back to autograd see the same model. The update is the one of
``torch.optim.Adam`` (no weight decay, no amsgrad); ``tests/test_fast_mlp.py`` checks it against
autograd and ``torch.optim.Adam`` step by step.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import torch as th
from torch import nn

from sb3_tocla.common.jit import JIT_FASTMATH, all_finite

__all__ = ["ACTIVATIONS", "FastMLP", "unsupported_reason"]

#: activation classes the kernels implement, and their codes
ACTIVATIONS: dict[type[nn.Module], int] = {nn.ReLU: 0, nn.Tanh: 1}
# output transforms
_LINEAR, _TANH_BOX = 0, 1
_NO_ROWS = np.zeros(0, dtype=np.int64)


@numba.njit(inline="always", **JIT_FASTMATH)
def _activate(z, hidden, activation):  # pragma: no cover - compiled
    if hidden:
        if activation == 1:
            return np.tanh(z)
        if z < 0.0:  # as torch's ReLU: NaN stays NaN
            return np.float32(0.0)
    return z


@numba.njit(**JIT_FASTMATH)
def _forward(weights, biases, x, scale, offset, outs, activation):  # pragma: no cover - compiled
    """Fill ``outs`` with the scaled input and the output of every layer (the last one is linear)."""
    n_layers = len(weights)
    batch = x.shape[0]
    x_scaled = outs[0]
    for b in range(batch):
        for j in range(x.shape[1]):
            x_scaled[b, j] = x[b, j] * scale[j] + offset[j]
    for layer in range(n_layers):
        w = weights[layer]
        bias = biases[layer]
        n_out, n_in = w.shape
        h_in = outs[layer]
        out = outs[layer + 1]
        hidden = layer < n_layers - 1
        # rows outside, batch inside (two inputs per sweep): a weight row is read once for the batch
        for i in range(n_out):
            for b in range(0, batch, 2):
                s0 = np.float32(0.0)
                s1 = np.float32(0.0)
                if b + 1 < batch:
                    for j in range(n_in):
                        s0 += w[i, j] * h_in[b, j]
                        s1 += w[i, j] * h_in[b + 1, j]
                else:
                    for j in range(n_in):
                        s0 += w[i, j] * h_in[b, j]
                out[b, i] = _activate(s0 + bias[i], hidden, activation)
                if b + 1 < batch:
                    out[b + 1, i] = _activate(s1 + bias[i], hidden, activation)


@numba.njit(**JIT_FASTMATH)
def _predict(weights, biases, x, scale, offset, outs, activation, output, low, half_range):  # pragma: no cover - compiled
    """The network's output after the output transform, and whether it is all finite."""
    _forward(weights, biases, x, scale, offset, outs, activation)
    z = outs[-1]
    result = np.empty_like(z)
    for b in range(z.shape[0]):
        for k in range(z.shape[1]):
            y = z[b, k]
            if output == 1:
                y = low[k] + (np.tanh(y) + np.float32(1.0)) * half_range[k]
            result[b, k] = y
    return result, all_finite(result)


@numba.njit(**JIT_FASTMATH)
def _gather(source, rows, target):  # pragma: no cover - compiled
    """Copy some rows of every layer's output into a smaller batch."""
    for layer in range(len(source)):
        src = source[layer]
        dst = target[layer]
        for r in range(rows.shape[0]):
            row = rows[r]
            # element by element: a slice assignment compiles numba's shape-mismatch error (string formatting), seconds
            for j in range(src.shape[1]):
                dst[r, j] = src[row, j]


@numba.njit(**JIT_FASTMATH)
def _adam_constants(steps, lr, beta1, beta2, eps):  # pragma: no cover - compiled
    # torch.optim.Adam (single tensor, not capturable): the step's scalars in float64, then float32
    for k in range(len(steps)):
        steps[k][0] += np.float32(1.0)
    step = np.float64(steps[0][0])
    step_size = np.float32(lr / (1.0 - beta1**step))
    inv_bias_correction2_sqrt = np.float32(1.0 / math.sqrt(1.0 - beta2**step))
    return step_size, inv_bias_correction2_sqrt, np.float32(1.0 - beta1), np.float32(beta2), np.float32(1.0 - beta2)


@numba.njit(inline="always", **JIT_FASTMATH)
def _adam(p, m, v, g, constants):  # pragma: no cover - compiled
    """One element of torch.optim.Adam's step: the new parameter and moments."""
    one_minus_beta1, beta2, one_minus_beta2, step_size, inv_bc2_sqrt, eps = constants
    m = m + one_minus_beta1 * (g - m)
    v = v * beta2 + one_minus_beta2 * (g * g)
    return p - step_size * (m / (np.sqrt(v) * inv_bc2_sqrt + eps)), m, v


@numba.njit(**JIT_FASTMATH)
def _backward_adam(
    weights, biases, exp_avgs_w, exp_avg_sqs_w, exp_avgs_b, exp_avg_sqs_b, steps, outs, grad_out, activation,
    lr, beta1, beta2, eps,
):  # fmt: skip  # pragma: no cover - compiled
    """Backpropagate ``grad_out`` (d loss / d last layer's output) and take one Adam step on every layer."""
    step_size, inv_bc2_sqrt, one_minus_beta1, beta2_32, one_minus_beta2 = _adam_constants(steps, lr, beta1, beta2, eps)
    constants = (one_minus_beta1, beta2_32, one_minus_beta2, step_size, inv_bc2_sqrt, np.float32(eps))
    n_layers = len(weights)
    batch = grad_out.shape[0]
    grad_top = grad_out
    for layer in range(n_layers - 1, -1, -1):
        w = weights[layer]
        m_w = exp_avgs_w[layer]
        v_w = exp_avg_sqs_w[layer]
        n_out, n_in = w.shape
        h_in = outs[layer]
        grad_in = np.zeros((batch, n_in), dtype=np.float32)
        if batch == 1:
            # one pass per row: the gradient g_i h_j, the error through the old weight, the Adam step
            hb = h_in[0]
            gb = grad_in[0]
            for i in range(n_out):
                row = w[i]
                m_row = m_w[i]
                v_row = v_w[i]
                g_i = grad_top[0, i]
                for j in range(n_in):
                    gb[j] += g_i * row[j]
                    row[j], m_row[j], v_row[j] = _adam(row[j], m_row[j], v_row[j], g_i * hb[j], constants)
        grad_row = np.empty(n_in, dtype=np.float32)
        for i in range(n_out if batch > 1 else 0):
            row = w[i]
            m_row = m_w[i]
            v_row = v_w[i]
            grad_row[:] = 0.0
            for b in range(batch):
                g_i = grad_top[b, i]
                if g_i != 0.0:
                    hb = h_in[b]
                    gb = grad_in[b]
                    for j in range(n_in):
                        grad_row[j] += g_i * hb[j]
                        gb[j] += g_i * row[j]
            for j in range(n_in):
                row[j], m_row[j], v_row[j] = _adam(row[j], m_row[j], v_row[j], grad_row[j], constants)
        bias = biases[layer]
        m_b = exp_avgs_b[layer]
        v_b = exp_avg_sqs_b[layer]
        for i in range(n_out):
            g = np.float32(0.0)
            for b in range(batch):
                g += grad_top[b, i]
            bias[i], m_b[i], v_b[i] = _adam(bias[i], m_b[i], v_b[i], g, constants)
        if layer > 0:
            # d loss / d pre-activation of the layer below, from its output h
            for b in range(batch):
                hb = h_in[b]
                gb = grad_in[b]
                for j in range(n_in):
                    h = hb[j]
                    if activation == 0:
                        if h <= 0.0:  # torch's threshold_backward
                            gb[j] = np.float32(0.0)
                    else:
                        gb[j] *= np.float32(1.0) - h * h
            grad_top = grad_in


@numba.njit(**JIT_FASTMATH)
def _train_value(
    weights, biases, exp_avgs_w, exp_avg_sqs_w, exp_avgs_b, exp_avg_sqs_b, steps, source, rows, outs, targets,
    activation, lr, beta1, beta2, eps,
):  # fmt: skip  # pragma: no cover - compiled
    """
    One Adam step on 0.5 mean (target - V)^2 from a forward pass (``outs``, or the ``rows`` of ``source``
    copied into ``outs`` first), returning V; no step if the loss is not finite.
    """
    if rows.shape[0] > 0:
        _gather(source, rows, outs)
    values = outs[-1][:, 0].copy()
    batch = values.shape[0]
    grad = np.empty((batch, 1), dtype=np.float32)
    for b in range(batch):
        grad[b, 0] = (values[b] - np.float32(targets[b])) / np.float32(batch)
    if all_finite(grad):
        _backward_adam(
            weights, biases, exp_avgs_w, exp_avg_sqs_w, exp_avgs_b, exp_avg_sqs_b, steps, outs, grad, activation,
            lr, beta1, beta2, eps,
        )  # fmt: skip
    return values


@numba.njit(**JIT_FASTMATH)
def _train_mean(
    weights, biases, exp_avgs_w, exp_avg_sqs_w, exp_avgs_b, exp_avg_sqs_b, steps, source, rows, outs, actions,
    sample_weights, denominator, low, half_range, activation, lr, beta1, beta2, eps,
):  # fmt: skip  # pragma: no cover - compiled
    """
    One Adam step on sum_i w_i 0.5 ||mu_i - a_i||^2 / denominator, mu = low + (tanh(z) + 1) half_range, from a
    forward pass (as in ``_train_value``); returns the loss before it (no step if it is not finite).
    """
    if rows.shape[0] > 0:
        _gather(source, rows, outs)
    z = outs[-1]
    batch, n_out = z.shape
    grad = np.empty((batch, n_out), dtype=np.float32)
    loss = 0.0
    for b in range(batch):
        w = np.float32(sample_weights[b] / denominator)
        sq = 0.0
        for k in range(n_out):
            t = np.tanh(z[b, k])
            diff = low[k] + (t + np.float32(1.0)) * half_range[k] - np.float32(actions[b, k])
            sq += np.float64(diff) * np.float64(diff)
            grad[b, k] = w * diff * half_range[k] * (np.float32(1.0) - t * t)
        loss += sample_weights[b] * 0.5 * sq
    loss /= denominator
    if np.isfinite(loss):
        _backward_adam(
            weights, biases, exp_avgs_w, exp_avg_sqs_w, exp_avgs_b, exp_avg_sqs_b, steps, outs, grad, activation,
            lr, beta1, beta2, eps,
        )  # fmt: skip
    return loss


def unsupported_reason(net: nn.Module, optimizer: th.optim.Optimizer) -> str | None:
    """
    Why the kernels cannot train ``net`` with ``optimizer``, or None when they can.

    :param net: the network, an ``nn.Sequential`` of ``Linear`` layers and one activation class
    :param optimizer: its optimiser
    :return: the reason, or None
    """
    layers = list(net) if isinstance(net, nn.Sequential) else []
    linears = layers[0::2]
    activations = layers[1::2]
    if not layers or not all(isinstance(layer, nn.Linear) for layer in linears) or len(linears) != len(activations) + 1:
        return "the network is not an MLP of Linear layers"
    if len({type(a) for a in activations}) > 1 or any(type(a) not in ACTIVATIONS for a in activations):
        return f"the activation is not one of {[a.__name__ for a in ACTIVATIONS]}"
    params = list(net.parameters())
    if any(p.device.type != "cpu" or p.dtype != th.float32 for p in params):
        return "the parameters are not float32 on the CPU"
    if type(optimizer) is not th.optim.Adam or len(optimizer.param_groups) != 1:
        return "the optimiser is not torch.optim.Adam with one parameter group"
    group = optimizer.param_groups[0]
    if [id(p) for p in group["params"]] != [id(p) for p in params]:
        return "the optimiser's parameters are not the network's, in order"
    if group["weight_decay"] != 0 or group["amsgrad"] or group["maximize"] or group.get("differentiable", False):
        return "the optimiser uses weight decay, amsgrad, maximize or differentiable"
    if isinstance(group["lr"], th.Tensor) or any(isinstance(b, th.Tensor) for b in group["betas"]):
        return "the optimiser's lr or betas are tensors"
    return None


class FastMLP:
    """
    The compiled forward pass and Adam training step of one MLP and its ``torch.optim.Adam``.

    Inputs are raw observations: the kernels apply the policy's observation scaling first. The
    parameters and Adam's moments are the torch tensors themselves (numpy views of them); after
    ``optimizer.load_state_dict`` the views are taken again at the next call.

    :param net: the network (see :func:`unsupported_reason` for what is supported)
    :param optimizer: its Adam optimiser
    :param input_scale: x -> x * input_scale + input_offset before the first layer
    :param input_offset: see ``input_scale``
    :param output: ``"linear"``, or ``"tanh_box"`` for ``low + (tanh(z) + 1) * half_range``
    :param low: lower bound of the box (``"tanh_box"``)
    :param half_range: half of the box's range (``"tanh_box"``)
    """

    def __init__(
        self,
        net: nn.Sequential,
        optimizer: th.optim.Adam,
        input_scale: np.ndarray | None = None,
        input_offset: np.ndarray | None = None,
        output: str = "linear",
        low: np.ndarray | None = None,
        half_range: np.ndarray | None = None,
    ) -> None:
        reason = unsupported_reason(net, optimizer)
        if reason is not None:
            raise ValueError(f"FastMLP cannot train this network: {reason}")
        if output not in ("linear", "tanh_box"):
            raise ValueError(f"output must be 'linear' or 'tanh_box', got {output!r}")
        if output == "tanh_box" and (low is None or half_range is None):
            raise ValueError("output='tanh_box' needs low and half_range")
        self.net = net
        self.optimizer = optimizer
        linears = list(net)[0::2]
        activations = list(net)[1::2]
        self.activation = ACTIVATIONS[type(activations[0])] if activations else 0
        self.widths = [linears[0].in_features] + [layer.out_features for layer in linears]
        in_dim = self.widths[0]
        self.input_scale = np.ones(in_dim, np.float32) if input_scale is None else np.asarray(input_scale, np.float32)
        self.input_offset = np.zeros(in_dim, np.float32) if input_offset is None else np.asarray(input_offset, np.float32)
        self.output = output
        self._output_code = _TANH_BOX if output == "tanh_box" else _LINEAR
        empty = np.zeros(0, dtype=np.float32)
        self.low = empty if low is None else np.ascontiguousarray(low, dtype=np.float32).ravel()
        self.half_range = empty if half_range is None else np.ascontiguousarray(half_range, dtype=np.float32).ravel()
        #: whether the last :meth:`forward` output was all finite
        self.finite = True
        self._work: dict[int, tuple[np.ndarray, ...]] = {}
        self._keep: dict[int, tuple[np.ndarray, ...]] = {}
        self._kept: tuple[np.ndarray, ...] | None = None
        self.bind()

    def bind(self) -> None:
        """Take numpy views of the parameters and of Adam's state (created in torch's format if missing)."""
        linears = list(self.net)[0::2]
        state = self.optimizer.state
        for p in self.net.parameters():
            if len(state[p]) == 0:
                # what torch.optim.Adam creates at its first step (step counter: a float32 scalar)
                state[p]["step"] = th.tensor(0.0, dtype=th.float32)
                state[p]["exp_avg"] = th.zeros_like(p, memory_format=th.preserve_format)
                state[p]["exp_avg_sq"] = th.zeros_like(p, memory_format=th.preserve_format)

        def view(t: th.Tensor) -> np.ndarray:
            assert t.is_contiguous()
            return t.detach().numpy()

        self._weights = tuple(view(layer.weight) for layer in linears)
        self._biases = tuple(view(layer.bias) for layer in linears)
        self._m_w = tuple(view(state[layer.weight]["exp_avg"]) for layer in linears)
        self._v_w = tuple(view(state[layer.weight]["exp_avg_sq"]) for layer in linears)
        self._m_b = tuple(view(state[layer.bias]["exp_avg"]) for layer in linears)
        self._v_b = tuple(view(state[layer.bias]["exp_avg_sq"]) for layer in linears)
        steps = []
        for p in self.net.parameters():
            step = state[p]["step"]
            if not isinstance(step, th.Tensor) or step.dtype != th.float32 or step.device.type != "cpu":
                state[p]["step"] = step = th.tensor(float(step), dtype=th.float32)
            steps.append(step.view(1).numpy())
        self._steps = tuple(steps)
        self._bound_state = state
        self._kept = None

    def _state(self) -> tuple:
        if self.optimizer.state is not self._bound_state:
            self.bind()  # the optimiser's state was replaced (load_state_dict)
        return self._weights, self._biases, self._m_w, self._v_w, self._m_b, self._v_b, self._steps

    def _hyper(self) -> tuple[float, float, float, float]:
        group = self.optimizer.param_groups[0]
        beta1, beta2 = group["betas"]
        return float(group["lr"]), float(beta1), float(beta2), float(group["eps"])

    def _buffers(self, pool: dict[int, tuple[np.ndarray, ...]], batch: int) -> tuple[np.ndarray, ...]:
        buffers = pool.get(batch)
        if buffers is None:
            buffers = pool[batch] = tuple(np.empty((batch, width), dtype=np.float32) for width in self.widths)
        return buffers

    def _layer_outputs(self, x: np.ndarray, rows: np.ndarray | None) -> tuple:
        # (source, rows, outs) for the kernels: rows of the kept forward pass when it is still
        # valid (the kernel copies them), else a new forward pass and no rows
        if rows is not None and self._kept is not None:
            source, outs = self._kept, self._buffers(self._work, len(rows))
            rows = np.asarray(rows, dtype=np.int64)
        else:
            x = np.ascontiguousarray(x, dtype=np.float32)
            source = outs = self._buffers(self._work, len(x))
            _forward(self._weights, self._biases, x, self.input_scale, self.input_offset, outs, self.activation)
            rows = _NO_ROWS
        self._kept = None  # the step that follows changes the weights
        return source, rows, outs

    def drop_kept(self) -> None:
        """Forget the kept forward pass (call it after changing the weights some other way)."""
        self._kept = None

    def forward(self, x: np.ndarray, keep: bool = False) -> np.ndarray:
        """
        The network's output (after the output transform) on a batch; :attr:`finite` says whether it is all finite.

        :param x: raw inputs, shape (batch, in_dim)
        :param keep: keep the layer outputs, so that the next training step on some of these rows
            (its ``rows`` argument) does not repeat the forward pass; any training step drops them
        :return: outputs, float32, shape (batch, out_dim)
        """
        x = np.ascontiguousarray(x, dtype=np.float32)
        outs = self._buffers(self._keep if keep else self._work, len(x))
        self._kept = outs if keep else None
        result, self.finite = _predict(
            self._weights, self._biases, x, self.input_scale, self.input_offset, outs, self.activation,
            self._output_code, self.low, self.half_range,
        )  # fmt: skip
        return result

    def train_value(self, x: np.ndarray, targets: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """
        One Adam step on ``0.5 mean (target - V(x))^2`` (a one-output network with a linear output).

        :param x: raw inputs, shape (batch, in_dim)
        :param targets: regression targets, float64, shape (batch,)
        :param rows: the rows of the kept forward pass that hold ``x`` (see :meth:`forward`), if any
        :return: V(x) before the step, float32, shape (batch,); no step is taken when the loss is not finite
        """
        state = self._state()
        return _train_value(
            *state, *self._layer_outputs(x, rows), np.asarray(targets, dtype=np.float64), self.activation, *self._hyper()
        )

    def train_mean(
        self, x: np.ndarray, actions: np.ndarray, weights: np.ndarray, denominator: int, rows: np.ndarray | None = None
    ) -> float:
        """
        One Adam step on ``sum_i w_i 0.5 ||mu(x_i) - a_i||^2 / denominator`` (a ``"tanh_box"`` output).

        :param x: raw inputs, shape (batch, in_dim)
        :param actions: the actions to move toward, shape (batch, out_dim)
        :param weights: one weight per sample, float64, shape (batch,)
        :param denominator: the loss's denominator
        :param rows: the rows of the kept forward pass that hold ``x`` (see :meth:`forward`), if any
        :return: the loss before the step; no step is taken when it is not finite
        """
        state = self._state()
        layer_outputs = self._layer_outputs(x, rows)
        actions = np.ascontiguousarray(actions, dtype=np.float32)
        return _train_mean(
            *state, *layer_outputs, actions, np.asarray(weights, dtype=np.float64), float(denominator), self.low,
            self.half_range, self.activation, *self._hyper(),
        )  # fmt: skip
