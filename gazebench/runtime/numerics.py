"""One optimiser step for every trainer, with the guard that a NaN or Inf never reaches the
weights: the loss and the gradient norm are checked before `optimizer.step()`, and a
non-finite one stops the run with a message naming the step and the loss term."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import torch

from gazebench.runtime.errors import NonFiniteError


def _value(x: torch.Tensor | float) -> float:
    return float(x.detach()) if isinstance(x, torch.Tensor) else float(x)


def optimizer_step(
    optimizer: torch.optim.Optimizer,
    loss: torch.Tensor,
    params: Iterable[torch.nn.Parameter],
    where: str,
    terms: Mapping[str, torch.Tensor | float] | None = None,
    max_grad_norm: float | None = None,
) -> float:
    """zero_grad, backward, (clip,) step; returns the loss. Raises NonFiniteError, before the
    step, when the loss, one of its `terms` or the gradient norm is not finite.

    `where` names the step for the message ("update 12, epoch 3, minibatch 5").
    """
    value = _value(loss)
    if not math.isfinite(value):
        bad = [f"{k}={_value(v)}" for k, v in (terms or {}).items() if not math.isfinite(_value(v))]
        raise NonFiniteError(
            f"{where}: the loss is {value}"
            + (f" (non-finite term: {', '.join(bad)})" if bad else "")
            + "; stopped before the weights changed"
        )
    params = [p for p in params if p.requires_grad]
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if max_grad_norm is not None:
        norm = torch.nn.utils.clip_grad_norm_(params, max_grad_norm)
    else:
        norm = torch.nn.utils.get_total_norm([p.grad for p in params if p.grad is not None])
    if not math.isfinite(float(norm)):
        optimizer.zero_grad(set_to_none=True)
        raise NonFiniteError(
            f"{where}: the gradient norm is {float(norm)} (loss {value}); "
            "stopped before the weights changed"
        )
    optimizer.step()
    return value
