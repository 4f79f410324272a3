"""Which learner trains a policy: the compiled one where the policy allows it, else autograd.

Above both kinds of learner (:mod:`sb3_tocla.common.learners`, :mod:`sb3_tocla.common.compiled_obgd`),
so that neither imports the other's module back.
"""

from __future__ import annotations

from sb3_tocla.common.compiled_obgd import CompiledObGDLearner, compiled_obgd_unsupported_reason
from sb3_tocla.common.learners import (
    AutogradLearner,
    CompiledLearner,
    Learner,
    ObGDLearner,
    compiled_unsupported_reason,
)
from sb3_tocla.common.obgd import ObGD, check_trace_decay
from sb3_tocla.common.policies import OnlineActorCriticPolicy

__all__ = ["make_learner"]


def make_learner(policy: OnlineActorCriticPolicy, trace_decay: float = 0.0) -> tuple[Learner, str | None]:
    """
    For ObGD optimisers the compiled ObGD learner where the policy allows it, else the autograd ObGD
    one; for the others the compiled learner where the policy allows it, else the autograd one.

    Call it again after the parameters or optimiser states were replaced (load, ``set_parameters``):
    the compiled learner holds views of them.

    :param policy: the policy
    :param trace_decay: the eligibility traces' decay gamma * lambda (ObGD only; 0 for none)
    :return: the learner, and why the compiled one does not apply (None when it does)
    """
    trace_decay = check_trace_decay(trace_decay)
    obgd = [isinstance(o, ObGD) for o in (policy.actor_optimizer, policy.critic_optimizer)]
    if any(obgd):
        if not all(obgd):
            raise ValueError("optimizer_class: ObGD must be the optimiser of both networks")
        reason = compiled_obgd_unsupported_reason(policy)
        return (ObGDLearner(policy, trace_decay) if reason is not None else CompiledObGDLearner(policy, trace_decay)), reason
    if trace_decay > 0.0:
        raise ValueError("eligibility traces need ObGD as the optimiser (policy_kwargs optimizer_class=ObGD)")
    reason = compiled_unsupported_reason(policy)
    return (AutogradLearner(policy) if reason is not None else CompiledLearner(policy)), reason
