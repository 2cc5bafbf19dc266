"""The agents' optimizer: PyTorch's fused Adam without its per-step Python bookkeeping.

At the ``cpu`` preset one ``sac`` update steps three optimizers of a few small tensors each. There,
``torch.optim.Adam(fused=True).step`` regroups its tensors by device and dtype and checks its options
before the one fused kernel runs: a step of the actor's six tensors took 118 µs against 86 µs for
:class:`FastAdam`, and the scalar temperature's 108 against 52 µs (one thread, with another job on the
machine; without the profiler, which inflates both). :class:`FastAdam` is that optimizer — same state,
same ``state_dict``, the same kernel — with the lists it hands the kernel kept between steps.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch
from torch import Tensor


class FastAdam(torch.optim.Adam):
    """``torch.optim.Adam(fused=True)`` for one parameter group, with its tensor lists cached.

    The first step, a step where some parameter has no gradient, and any configuration the fast path
    does not cover (several groups, amsgrad, maximize, tensor learning rates, step hooks) run
    :meth:`torch.optim.Adam.step` itself, so every step updates exactly the parameters and state that
    it would, bit for bit (``tests/test_agents.py``). Loading a state, a copy or an unpickling drops the
    cache.

    Args:
        params: the parameters. lr, betas, eps, weight_decay: as :class:`torch.optim.Adam`.
    """

    def __init__(
        self,
        params: Iterable[Tensor],
        lr: float = 1e-3,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
        weight_decay: float = 0.0,
    ) -> None:
        super().__init__(params, lr=lr, betas=betas, eps=eps, weight_decay=weight_decay, fused=True)
        self._state_lists: tuple[list[Tensor], list[Tensor], list[Tensor]] | None = None

    def __setstate__(self, state) -> None:  # copy, pickle and load_state_dict come through here
        super().__setstate__(state)
        self._state_lists = None

    def zero_grad(self, set_to_none: bool = True) -> None:
        if not set_to_none:
            return super().zero_grad(set_to_none=False)
        for group in self.param_groups:
            for p in group["params"]:
                p.grad = None

    def _fast_path(self) -> bool:
        if len(self.param_groups) != 1 or self._optimizer_step_pre_hooks or self._optimizer_step_post_hooks:
            return False
        g = self.param_groups[0]
        return not (g["amsgrad"] or g["maximize"] or isinstance(g["lr"], Tensor) or g["differentiable"])

    def _cache_state(self) -> None:
        """The exp_avg / exp_avg_sq / step lists of the one group, once every parameter has state."""
        params = self.param_groups[0]["params"]
        states = [self.state.get(p) for p in params]
        if not all(states) or len({(p.device, p.dtype) for p in params}) != 1:
            self._state_lists = None
            return
        self._state_lists = tuple([s[key] for s in states] for key in ("exp_avg", "exp_avg_sq", "step"))

    @torch.no_grad()
    def step(self, closure=None):
        """One Adam step (see the class docstring for when it defers to :class:`torch.optim.Adam`)."""
        if closure is not None or not self._fast_path():
            return super().step(closure)
        group = self.param_groups[0]
        params = group["params"]
        grads = [p.grad for p in params]
        if self._state_lists is None or any(g is None for g in grads):
            out = super().step()
            self._cache_state()
            return out
        exp_avgs, exp_avg_sqs, steps = self._state_lists
        beta1, beta2 = group["betas"]
        torch._foreach_add_(steps, 1)
        torch._fused_adam_(
            params,
            grads,
            exp_avgs,
            exp_avg_sqs,
            [],
            steps,
            amsgrad=False,
            lr=group["lr"],
            beta1=beta1,
            beta2=beta2,
            weight_decay=group["weight_decay"],
            eps=group["eps"],
            maximize=False,
            grad_scale=None,
            found_inf=None,
        )
        return None


__all__ = ["FastAdam"]
