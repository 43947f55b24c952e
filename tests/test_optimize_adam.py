"""svgshade's Adam against torch.optim.Adam: the same steps, bit for bit, and checkpoints that cross."""

from __future__ import annotations

import subprocess
import sys

import torch

from svgshade.optimize.adam import Adam


def _groups(seed: int) -> list[dict]:
    g = torch.Generator().manual_seed(seed)
    a = torch.randn(7, 2, generator=g, requires_grad=True)
    b = torch.randn(3, 2, generator=g, requires_grad=True)
    c = torch.rand(4, generator=g, requires_grad=True)
    return [{"params": [a, b], "lr": 0.3, "base_lr": 0.3, "points": True}, {"params": [c], "lr": 0.01}]


def _run(opt_cls: type, groups: list[dict], steps: int, start: int = 0) -> None:
    opt = opt_cls(groups)
    _steps(opt, groups, start, steps)


def _steps(opt, groups: list[dict], start: int, steps: int) -> None:
    for i in range(start, start + steps):
        for gi, grp in enumerate(opt.param_groups):  # the loop's schedule changes lr every step
            grp["lr"] = (0.3, 0.01)[gi] * (1.0 + 0.01 * i)
        opt.zero_grad(set_to_none=True)
        params = [p for grp in groups for p in grp["params"]]
        loss = sum(((p - 0.1 * i) ** 2 * torch.linspace(0.5, 2.0, p.numel()).reshape(p.shape)).sum()
                   for p in params)
        loss.backward()
        if i % 5 == 3:
            params[1].grad = None  # a parameter without a gradient this step is left alone
        opt.step()


def test_steps_bit_identical_to_torch() -> None:
    ours, theirs = _groups(0), _groups(0)
    _run(Adam, ours, 40)
    _run(torch.optim.Adam, theirs, 40)
    start = _groups(0)
    for ga, gb, g0 in zip(ours, theirs, start, strict=True):
        for pa, pb, p0 in zip(ga["params"], gb["params"], g0["params"], strict=True):
            assert torch.equal(pa, pb)
            assert (pa - p0).abs().min() > 1e-3  # every parameter moved


def test_state_dicts_cross_both_ways() -> None:
    """A checkpoint written by torch's Adam resumes in ours (old work folders) and back."""
    ref = _groups(1)
    _run(torch.optim.Adam, ref, 30)
    for first, second in ((torch.optim.Adam, Adam), (Adam, torch.optim.Adam)):
        groups = _groups(1)
        opt = first(groups)
        _steps(opt, groups, 0, 12)
        sd = opt.state_dict()
        opt2 = second(groups)
        opt2.load_state_dict(sd)
        _steps(opt2, groups, 12, 18)
        for ga, gb in zip(groups, ref, strict=True):
            for pa, pb in zip(ga["params"], gb["params"], strict=True):
                assert torch.equal(pa, pb), (first.__name__, second.__name__)


def test_mismatched_state_is_refused() -> None:
    opt = Adam(_groups(2))
    sd = opt.state_dict()
    sd["param_groups"] = sd["param_groups"][:1]
    try:
        opt.load_state_dict(sd)
    except ValueError as exc:
        assert "parameter groups" in str(exc)
    else:
        raise AssertionError("a state for other groups was taken")


def test_optimization_does_not_import_dynamo() -> None:
    """The reason this class exists: torch.optim pulls in torch._dynamo (seconds) on first use."""
    code = ("import sys, torch\nfrom svgshade.optimize.adam import Adam\n"
            "p = torch.zeros(3, requires_grad=True)\nopt = Adam([p])\n(p - 1).pow(2).sum().backward()\n"
            "opt.step()\nprint('torch._dynamo' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
