"""Central finite differences against autograd, shared by the gradient tests."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch


def central_differences(loss: Callable[[], torch.Tensor], params: Sequence[tuple[str, torch.Tensor]],
                        rng: np.random.Generator, n: int, eps: float, rtol: float,
                        require_effect: bool = False) -> tuple[int, int, set[str]]:
    """(checked, skipped, names checked): ``n`` random entries of each float64 leaf in ``params``,
    autograd of ``loss()`` against (L(x+eps) - L(x-eps)) / 2eps. An entry whose one-sided
    differences disagree has a kink within ``eps`` and is skipped; the caller bounds how many.
    ``require_effect``: every parameter must move the loss."""
    base = loss()
    base.backward()
    l0 = base.item()
    checked = skipped = 0
    names: set[str] = set()
    for name, t in params:
        assert t.grad is not None and torch.isfinite(t.grad).all(), name
        flat, g = t.data.view(-1), t.grad.view(-1)
        scale = float(g.abs().max()) + 1e-12
        if require_effect:
            assert scale > 1e-6, name
        for j in rng.choice(flat.numel(), min(n, flat.numel()), replace=False):
            old = flat[j].item()
            with torch.no_grad():
                flat[j] = old + eps
                lp = loss().item()
                flat[j] = old - eps
                lm = loss().item()
                flat[j] = old
            fwd, bwd = (lp - l0) / eps, (l0 - lm) / eps
            if abs(fwd - bwd) > 1e-3 * max(abs(fwd), abs(bwd), 1e-3 * scale):
                skipped += 1
                continue
            fd = (lp - lm) / (2 * eps)
            an = g[j].item()
            assert abs(an - fd) <= rtol * abs(fd) + 1e-6 * scale, (name, int(j), an, fd)
            checked += 1
            names.add(name)
    return checked, skipped, names
