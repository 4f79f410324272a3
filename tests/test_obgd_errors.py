"""ObGD refuses what would silently ruin a network: a non-finite error, a trace decay outside [0, 1], a bad group setting."""

import math

import numpy as np
import pytest
import torch as th
from torch import nn

from sb3_tocla.common.obgd import ObGD


def traced_optimiser() -> tuple[nn.Linear, ObGD]:
    """A network one traced step in, with fresh gradients: parameters, traces and ``.grad`` all set."""
    th.manual_seed(0)
    net = nn.Linear(3, 1)
    optimiser = ObGD(net.parameters(), lr=0.1)
    net(th.ones(1, 3)).sum().backward()
    optimiser.step_toward(0.5, trace_decay=0.5)
    net.zero_grad()
    net(th.full((1, 3), 2.0)).sum().backward()
    return net, optimiser


def snapshot(net: nn.Linear, optimiser: ObGD) -> list[th.Tensor]:
    return [t.detach().clone() for p in net.parameters() for t in (p, p.grad, optimiser.state[p]["trace"])]


def assert_unchanged(before: list[th.Tensor], net: nn.Linear, optimiser: ObGD) -> None:
    after = snapshot(net, optimiser)
    assert all(th.equal(a, b) for a, b in zip(before, after, strict=True))


@pytest.mark.parametrize("error", [math.nan, math.inf, -math.inf, np.float64("nan"), th.tensor(math.inf)])
@pytest.mark.parametrize("trace_decay", [0.0, 0.5])
def test_a_non_finite_error_is_refused_and_nothing_moves(error, trace_decay):
    net, optimiser = traced_optimiser()
    before = snapshot(net, optimiser)
    with pytest.raises(ValueError, match="error must be a finite number"):
        optimiser.step_toward(error, trace_decay)
    assert_unchanged(before, net, optimiser)
    assert all(th.isfinite(p).all() for p in net.parameters())


@pytest.mark.parametrize("error", ["0.5", None, True, th.ones(2)])
def test_an_error_that_is_not_one_number_is_refused(error):
    net, optimiser = traced_optimiser()
    before = snapshot(net, optimiser)
    with pytest.raises(ValueError, match="error must be a finite number"):
        optimiser.step_toward(error)
    assert_unchanged(before, net, optimiser)


@pytest.mark.parametrize("trace_decay", [-0.5, math.nan, 1.5, math.inf, True, "0.5"])
def test_a_trace_decay_outside_0_1_is_refused_and_nothing_moves(trace_decay):
    net, optimiser = traced_optimiser()
    before = snapshot(net, optimiser)
    with pytest.raises(ValueError, match=r"trace_decay must be a number in \[0, 1\]"):
        optimiser.step_toward(0.5, trace_decay)
    assert_unchanged(before, net, optimiser)


def test_the_numbers_allowed_step_as_a_float_does():
    """numpy scalars, one-element tensors and the bounds 0 and 1 of the trace decay are steps like any other."""
    results = []
    for error, trace_decay in [(0.5, 1.0), (np.float64(0.5), np.float32(1.0)), (th.tensor(0.5), 1), (0.5, 1.0)]:
        net, optimiser = traced_optimiser()
        size = optimiser.step_toward(error, trace_decay)
        results.append((size, [p.detach().clone() for p in net.parameters()]))
    reference_size, reference = results[0]
    for size, parameters in results[1:]:
        assert size == pytest.approx(reference_size)
        assert all(th.allclose(a, b) for a, b in zip(reference, parameters, strict=True))
    net, optimiser = traced_optimiser()
    before = snapshot(net, optimiser)
    optimiser.step_toward(0.5, 0.0)  # no trace: the parameters move along grad y, the traces stay as they were
    assert th.equal(optimiser.state[net.weight]["trace"], before[2])
    assert not th.equal(net.weight.detach(), before[0])


@pytest.mark.parametrize("trace_decay", [-0.5, math.nan, 1.5])
def test_check_trace_decay_names_the_parameter(trace_decay):
    from sb3_tocla.common.obgd import check_trace_decay

    with pytest.raises(ValueError, match="trace_decay"):
        check_trace_decay(trace_decay)
    assert check_trace_decay(np.float32(0.5)) == 0.5 and type(check_trace_decay(1)) is float


@pytest.mark.parametrize("name, value", [("lr", -1.0), ("lr", math.nan), ("kappa", 0.0), ("kappa", math.inf), ("lr", "1")])
def test_a_parameter_groups_own_settings_are_checked(name, value):
    # lr may be 0 (no step, as torch's optimisers allow), kappa may not
    bound = ">=" if name == "lr" else ">"
    with pytest.raises(ValueError, match=f"parameter group's {name} must be a finite number {bound} 0"):
        ObGD([{"params": [nn.Parameter(th.zeros(1))], name: value}])
    optimiser = ObGD([nn.Parameter(th.zeros(1))])
    with pytest.raises(ValueError, match=f"parameter group's {name}"):
        optimiser.add_param_group({"params": [nn.Parameter(th.zeros(1))], name: value})
    assert len(optimiser.param_groups) == 1
    optimiser.add_param_group({"params": [nn.Parameter(th.zeros(1))], name: np.float32(0.5)})
    assert type(optimiser.param_groups[1][name]) is float


@pytest.mark.parametrize("trace_decay", [-0.5, float("nan"), 1.5])
def test_the_learners_refuse_a_trace_decay_outside_0_1(trace_decay):
    # the compiled kernels and the fused step read the learner's trace decay: it is refused there, once
    from sb3_tocla import StreamAC
    from sb3_tocla.common.learner_choice import make_learner
    from sb3_tocla.common.learners import ObGDLearner

    model = StreamAC("MlpPolicy", "Pendulum-v1", seed=0)
    with pytest.raises(ValueError, match="trace_decay must be a number in"):
        make_learner(model.policy, trace_decay)
    with pytest.raises(ValueError, match="trace_decay must be a number in"):
        ObGDLearner(model.policy, trace_decay)


def test_a_step_size_of_zero_takes_no_step():
    # SB3 loads a model only to act with a learning rate of 0 (the Zoo's enjoy)
    net, optimiser = traced_optimiser()
    optimiser.param_groups[0]["lr"] = 0.0
    before = [p.detach().clone() for p in net.parameters()]
    net(th.ones(1, 3)).sum().backward()
    optimiser.step_toward(0.5, trace_decay=0.5)
    assert all(th.equal(a, b) for a, b in zip(before, net.parameters(), strict=True))
    assert ObGD(nn.Linear(2, 1).parameters(), lr=0.0).param_groups[0]["lr"] == 0.0
