"""Pretrained models svgshade loads from local weights (never downloaded)."""

from __future__ import annotations

from .clip import ClipModel, OpenAICLIP, OpenAIClipConfig, build_openai_clip, load_clip, openai_state_dict

__all__ = [
    "ClipModel", "OpenAICLIP", "OpenAIClipConfig", "build_openai_clip", "load_clip", "openai_state_dict",
]
