"""The first-order solver both stages share: Adam on leaf tensors with convergence-based early stopping."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import torch

from .config import EarlyStopConfig

ProgressFn = Callable[[str, int, int], None]


@dataclass
class SolveReport:
    """How a run ended: steps taken, whether early stopping fired, the best total loss and the wall time."""

    steps: int
    stopped_early: bool
    best_loss: float
    seconds: float
    stationary_start: bool = False  # not run: the start is a minimum to first order (grasping.start_is_stationary)


def run_adam(
    params: list[torch.Tensor],
    loss_fn: Callable[[], torch.Tensor],
    steps: int,
    lr: float,
    early_stop: EarlyStopConfig,
    stage: str = "",
    progress: ProgressFn | None = None,
    on_step: Callable[[int], None] | None = None,
) -> SolveReport:
    """Minimise ``loss_fn()`` over ``params`` (updated in place) with Adam for up to ``steps`` steps.

    Early stopping (when enabled): every ``check_every`` steps the current total is compared with the best seen;
    an improvement counts when it is below best * (1 - rel_tol). The run stops when none happened for
    ``patience`` steps (after ``min_steps``): up to ``max_lr_decays`` times the run then restarts from the best
    point with the step size multiplied by ``lr_decay`` (Adam at a constant step size ends on a noise floor set
    by it), after that it stops. The parameters keep the values of the best checked step, so an oscillating
    tail never makes the result worse than what was reached. ``on_step(step)`` runs before each
    step (contact re-matching). ``progress(stage, step, total)`` is called every ``check_every`` steps.
    """
    t0 = time.perf_counter()
    if steps <= 0 or not params:
        with torch.no_grad():
            value = float(loss_fn()) if params or steps <= 0 else float("nan")
        return SolveReport(0, False, value, time.perf_counter() - t0)
    opt = torch.optim.Adam(params, lr=lr)
    decays = 0
    best = float("inf")
    best_params = [p.detach().clone() for p in params]
    last_improve = 0
    check = max(1, int(early_stop.check_every))
    step = 0
    stopped = False
    for step in range(1, steps + 1):
        if on_step is not None:
            on_step(step)
        opt.zero_grad(set_to_none=True)
        loss = loss_fn()
        loss.backward()
        value = float(loss.detach())
        if step % check == 0 or step == 1:
            if value < best * (1.0 - early_stop.rel_tol) or best == float("inf"):
                best = value
                last_improve = step
                best_params = [p.detach().clone() for p in params]
            elif value < best:
                best = value
                best_params = [p.detach().clone() for p in params]
            if progress is not None:
                progress(stage, step, steps)
            if (early_stop.enabled and step >= early_stop.min_steps
                    and step - last_improve >= early_stop.patience):
                if decays < early_stop.max_lr_decays:
                    # a plateau at this step size: continue from the best point with a smaller step
                    decays += 1
                    last_improve = step
                    with torch.no_grad():
                        for p, b in zip(params, best_params):
                            p.copy_(b)
                    for group in opt.param_groups:
                        group["lr"] *= early_stop.lr_decay
                else:
                    stopped = True
                    break
        opt.step()
    # the final parameters after the last update are evaluated too
    with torch.no_grad():
        final = float(loss_fn())
    if final <= best:
        best = final
    else:
        with torch.no_grad():
            for p, b in zip(params, best_params):
                p.copy_(b)
    if progress is not None:
        progress(stage, step, steps)
    return SolveReport(step, stopped, best, time.perf_counter() - t0)
