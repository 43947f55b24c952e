"""A tiny array namespace so that geometry is written once and runs on numpy or on torch.

Why: stroke expansion (``stroke_expand.py``) is needed twice, differentiable (torch autograd gives
d/d control points and width) and forward-only (``svgshade render`` must not import torch, ~2 s).
Writing its math against these few ops keeps a single copy: :class:`NumpyArrays` for numpy
arrays (the twin, the forward path) and :class:`TorchArrays` for tensors (torch is imported only
there). :func:`arrays_for` picks one from an array's type. Index arrays are always numpy int64 on
the caller's side (``ix`` turns them into the backend's index type); masks are numpy bool.
(``composite.NumpyOps`` / ``TorchOps`` do the same for the compositing math, with its own ops.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

_HYPOT = np.frompyfunc(math.hypot, 2, 1)


class NumpyArrays:
    """The namespace for numpy arrays of one float dtype (float32 in the forward path)."""

    def __init__(self, dtype: Any = np.float32) -> None:
        self.dtype = np.dtype(dtype)

    # Transcendentals, norms and running sums are taken in float64 and rounded to the dtype, in
    # both namespaces: numpy's and torch's float32 kernels round differently (sin, atan2, a norm
    # or a cumsum differ in the last bit on up to half the inputs), float64 ones round the same.
    def _f(self, fn: Any, *xs: Any) -> np.ndarray:
        return fn(*(np.asarray(x, np.float64) for x in xs)).astype(self.dtype, copy=False)

    def sin(self, x: Any) -> np.ndarray:
        return self._f(np.sin, x)

    def cos(self, x: Any) -> np.ndarray:
        return self._f(np.cos, x)

    def sqrt(self, x: Any) -> np.ndarray:
        return self._f(np.sqrt, x)

    def atan2(self, y: Any, x: Any) -> np.ndarray:
        return self._f(np.arctan2, y, x)

    def hypot(self, x: Any, y: Any) -> np.ndarray:
        # math.hypot's rounding: np.hypot's differs in the last bit on ~0.2 % of inputs, torch.hypot's
        # does not (2 million random pairs)
        return self._f(lambda a, b: np.asarray(_HYPOT(a, b), np.float64), x, y)

    @staticmethod
    def ix(idx: Any) -> np.ndarray:
        return np.asarray(idx, np.int64)

    @staticmethod
    def np(x: Any) -> np.ndarray:
        """A float64 numpy copy of x (the decisions are taken in float64 numpy)."""
        return np.asarray(x, np.float64)

    @staticmethod
    def host(x: Any) -> np.ndarray:
        """x as a numpy array of its own dtype (ints stay ints)."""
        return np.asarray(x)

    @staticmethod
    def wrap(a: np.ndarray) -> np.ndarray:
        """A numpy array (any dtype) as this backend's array, dtype kept."""
        return a

    def const(self, x: Any) -> np.ndarray:
        return np.asarray(x, self.dtype)

    def scalar(self, v: Any) -> np.ndarray:
        """A number or 0-d tensor (detached) as a 0-d array of the dtype."""
        return np.asarray(float(v.detach()) if hasattr(v, "detach") else float(v), self.dtype)

    @staticmethod
    def clip(x: Any, lo: float, hi: float) -> np.ndarray:
        return np.clip(x, lo, hi)

    @staticmethod
    def running_max(x: np.ndarray) -> np.ndarray:
        """Running maximum along axis 0; a NaN keeps the maximum before it (as Python's max(m, nan))."""
        return np.fmax.accumulate(x, 0)

    def zeros(self, shape: tuple[int, ...]) -> np.ndarray:
        return np.zeros(shape, self.dtype)

    @staticmethod
    def zeros_like(x: np.ndarray) -> np.ndarray:
        return np.zeros_like(x)

    @staticmethod
    def copy(x: np.ndarray) -> np.ndarray:
        return x.copy()

    @staticmethod
    def stack(xs: Sequence[Any], axis: int) -> np.ndarray:
        return np.stack(list(xs), axis)

    @staticmethod
    def cat(xs: Sequence[Any], axis: int = 0) -> np.ndarray:
        return np.concatenate(list(xs), axis)

    def norm(self, x: np.ndarray, axis: int, keepdims: bool = False) -> np.ndarray:
        return self._f(lambda v: np.sqrt((v * v).sum(axis=axis, keepdims=keepdims)), x)

    @staticmethod
    def where(c: np.ndarray, a: Any, b: Any) -> np.ndarray:
        return np.where(c, a, b)

    @staticmethod
    def clamp_min(x: np.ndarray, lo: float) -> np.ndarray:
        return np.maximum(x, x.dtype.type(lo))

    @staticmethod
    def put(x: np.ndarray, idx: np.ndarray, v: Any) -> np.ndarray:
        """x with rows ``idx`` replaced by v (a new array: torch's out-of-place index_put)."""
        y = x.copy()
        y[idx] = v
        return y

    def cumsum(self, x: np.ndarray) -> np.ndarray:
        return self._f(lambda v: np.cumsum(v, 0), x)

    @staticmethod
    def einsum(spec: str, *xs: Any) -> np.ndarray:
        return np.einsum(spec, *xs)


class TorchArrays:
    """The same namespace for torch tensors of one dtype and device: autograd flows through."""

    def __init__(self, dtype: Any, device: Any) -> None:
        import torch

        self.torch, self.dtype, self.device = torch, dtype, device

    def _f(self, fn: Any, *xs: Any) -> Any:
        """fn in float64, rounded to the dtype (as NumpyArrays._f: the same bits)."""
        return fn(*(x.to(self.torch.float64) for x in xs)).to(self.dtype)

    def sin(self, x: Any) -> Any:
        return self._f(self.torch.sin, x)

    def cos(self, x: Any) -> Any:
        return self._f(self.torch.cos, x)

    def sqrt(self, x: Any) -> Any:
        return self._f(self.torch.sqrt, x)

    def atan2(self, y: Any, x: Any) -> Any:
        return self._f(self.torch.atan2, y, x)

    def hypot(self, x: Any, y: Any) -> Any:
        return self._f(self.torch.hypot, x, y)

    def ix(self, idx: Any) -> Any:
        return self.torch.from_numpy(np.asarray(idx, np.int64)).to(self.device)

    @staticmethod
    def np(x: Any) -> np.ndarray:
        return x.detach().cpu().numpy().astype(np.float64)

    @staticmethod
    def host(x: Any) -> np.ndarray:
        return x.detach().cpu().numpy()

    def wrap(self, a: np.ndarray) -> Any:
        return self.torch.from_numpy(np.ascontiguousarray(a))

    def const(self, x: Any) -> Any:
        return self.torch.as_tensor(np.asarray(x), dtype=self.dtype, device=self.device)

    def scalar(self, v: Any) -> Any:
        """A number or 0-d tensor as a 0-d tensor of the dtype (a tensor keeps its autograd)."""
        if isinstance(v, self.torch.Tensor):
            return v.to(self.dtype).reshape(())
        return self.torch.tensor(float(v), dtype=self.dtype, device=self.device)

    @staticmethod
    def clip(x: Any, lo: float, hi: float) -> Any:
        return x.clamp(lo, hi)

    def running_max(self, x: Any) -> Any:
        return self.torch.cummax(x, 0).values  # (a NaN carries on here)

    def zeros(self, shape: tuple[int, ...]) -> Any:
        return self.torch.zeros(shape, dtype=self.dtype, device=self.device)

    def zeros_like(self, x: Any) -> Any:
        return self.torch.zeros_like(x)

    @staticmethod
    def copy(x: Any) -> Any:
        return x.clone()

    def stack(self, xs: Sequence[Any], axis: int) -> Any:
        return self.torch.stack(list(xs), axis)

    def cat(self, xs: Sequence[Any], axis: int = 0) -> Any:
        return self.torch.cat(list(xs), axis)

    def norm(self, x: Any, axis: int, keepdims: bool = False) -> Any:
        # vector_norm: a zero vector gets gradient 0 (sqrt of a sum of squares would give nan)
        return self._f(lambda v: self.torch.linalg.vector_norm(v, dim=axis, keepdim=keepdims), x)

    def where(self, c: Any, a: Any, b: Any) -> Any:
        t = self.torch
        if isinstance(c, np.ndarray):
            c = t.from_numpy(c).to(self.device)
        return t.where(c, a, b)

    def clamp_min(self, x: Any, lo: float) -> Any:
        return self.torch.clamp(x, min=lo)

    def put(self, x: Any, idx: np.ndarray, v: Any) -> Any:
        return x.index_put((self.ix(idx),), v)

    def cumsum(self, x: Any) -> Any:
        return self._f(lambda v: self.torch.cumsum(v, 0), x)

    def einsum(self, spec: str, *xs: Any) -> Any:
        return self.torch.einsum(spec, *xs)


def arrays_for(x: Any) -> NumpyArrays | TorchArrays:
    """The namespace of x's kind: numpy for an ndarray, torch (x's dtype, device) otherwise."""
    if isinstance(x, np.ndarray):
        return NumpyArrays(x.dtype)
    return TorchArrays(x.dtype, x.device)
