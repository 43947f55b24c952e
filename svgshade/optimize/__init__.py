"""Stage 3: optimize the aligned Scene's control points and colours towards the customized image."""

from __future__ import annotations

from .losses import ClipConvLoss, CombinedLoss, PyramidLoss, build_image_loss
from .procrustes import LocalProcrustes

__all__ = ["ClipConvLoss", "CombinedLoss", "LocalProcrustes", "PyramidLoss", "build_image_loss"]
