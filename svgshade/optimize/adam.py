"""Adam, as ``torch.optim.Adam`` computes it, without ``torch.optim``.

Why: the first ``torch.optim`` optimizer of a process imports ``torch._dynamo`` (its methods are
wrapped in ``torch._disable_dynamo``), about 3 s on a 2-core machine: as long as importing torch
itself, and 15 % of the 20 s a customization may take. This class runs the same arithmetic as
torch's single-tensor CPU path (defaults ``betas=(0.9, 0.999)``, ``eps=1e-8``, no weight decay,
no amsgrad; the same in-place operations in the same order, so the steps are bit-identical), with
the parts of the ``Optimizer`` interface the optimization loop uses: ``param_groups`` (a group's
``lr`` may change between steps), ``zero_grad``, ``step``, and ``state_dict`` /
``load_state_dict`` in torch's format, so checkpoints written with ``torch.optim.Adam`` resume.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import torch

Group = dict[str, Any]


class Adam:
    """``torch.optim.Adam(groups)`` with its defaults (see the module docstring)."""

    def __init__(self, params: Iterable[torch.Tensor] | Iterable[Group], lr: float = 1e-3,
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        groups = list(params)
        if not groups:
            raise ValueError("Adam got an empty parameter list")
        if not isinstance(groups[0], dict):
            groups = [{"params": groups}]
        self.defaults = {"lr": lr, "betas": betas, "eps": eps, "weight_decay": 0.0, "amsgrad": False}
        self.param_groups: list[Group] = []
        for g in groups:
            group = {**self.defaults, **g, "params": list(g["params"])}
            if not all(isinstance(p, torch.Tensor) for p in group["params"]):
                raise TypeError("Adam: every parameter must be a tensor")
            self.param_groups.append(group)
        self.state: dict[torch.Tensor, dict[str, torch.Tensor]] = {}

    def _params(self) -> list[torch.Tensor]:
        return [p for g in self.param_groups for p in g["params"]]

    def zero_grad(self, set_to_none: bool = True) -> None:
        for p in self._params():
            if p.grad is None:
                continue
            if set_to_none:
                p.grad = None
            else:
                p.grad.detach_().zero_()

    @torch.no_grad()
    def step(self) -> None:
        for g in self.param_groups:
            lr, (beta1, beta2), eps = g["lr"], g["betas"], g["eps"]
            for p in g["params"]:
                if p.grad is None:
                    continue
                st = self.state.get(p)
                if st is None:
                    st = self.state[p] = {
                        "step": torch.tensor(0.0),
                        "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                        "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format),
                    }
                st["step"] += 1
                exp_avg, exp_avg_sq, grad = st["exp_avg"], st["exp_avg_sq"], p.grad
                exp_avg.lerp_(grad, 1 - beta1)
                exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
                step = st["step"].item()
                bias_correction1 = 1 - beta1**step
                bias_correction2 = 1 - beta2**step
                step_size = lr / bias_correction1
                denom = (exp_avg_sq.sqrt() / bias_correction2**0.5).add_(eps)
                p.addcdiv_(exp_avg, denom, value=-step_size)

    def state_dict(self) -> dict[str, Any]:
        """torch's layout: parameters by their index across the groups."""
        index = {id(p): i for i, p in enumerate(self._params())}
        groups, i = [], 0
        for g in self.param_groups:
            n = len(g["params"])
            groups.append({**{k: v for k, v in g.items() if k != "params"}, "params": list(range(i, i + n))})
            i += n
        state = {index[id(p)]: {k: v.clone() for k, v in s.items()} for p, s in self.state.items()}
        return {"state": state, "param_groups": groups}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Take back a state (ours or ``torch.optim.Adam``'s) for the same parameter groups."""
        saved = sd["param_groups"]
        if len(saved) != len(self.param_groups) or any(
                len(s["params"]) != len(g["params"]) for s, g in zip(saved, self.param_groups, strict=True)):
            raise ValueError("the saved optimizer state has other parameter groups than this one")
        by_index = {}
        for s, g in zip(saved, self.param_groups, strict=True):
            for k, v in s.items():
                if k != "params":
                    g[k] = tuple(v) if k == "betas" else v
            by_index.update(zip(s["params"], g["params"], strict=True))
        self.state = {}
        for i, s in sd["state"].items():
            p = by_index[int(i)]
            self.state[p] = {"step": torch.as_tensor(s["step"], dtype=torch.float32).clone(),
                             "exp_avg": s["exp_avg"].to(p).clone(),
                             "exp_avg_sq": s["exp_avg_sq"].to(p).clone()}
