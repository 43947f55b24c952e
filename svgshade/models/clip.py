"""CLIP models from local weights: Hugging Face CLIP directories and OpenAI/open_clip checkpoints.

Two stages need CLIP: the optimization's ``clip`` loss (intermediate activations of the ResNet-101
image tower, as CLIPasso) and the concept stage's ranking plus the Sim_exp / Sim_CLIP metrics
(ViT-B/32 embeddings). :func:`load_clip` turns whatever the user points at into one
:class:`ClipModel` with a single interface, so that no caller cares about the checkpoint format.

The ResNet (and ViT) towers of OpenAI's CLIP are written here in plain torch with OpenAI's state
dict key names (open_clip uses the same ones), and their configuration is inferred from the state
dict's shapes the way OpenAI's ``build_model`` does, so any RN50/RN101/RN50x4/... checkpoint loads
without open_clip installed. Nothing is ever downloaded.
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import nn

from ..errors import InputError, ModelNotFoundError

# OpenAI CLIP's image normalization (open_clip's OPENAI_DATASET_MEAN / STD).
CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)

# File names recognized inside a directory, in order of preference.
_OPEN_CLIP_WEIGHTS = ("open_clip_model.safetensors", "open_clip_pytorch_model.bin")
_CHECKPOINT_SUFFIXES = (".pt", ".pth", ".bin", ".safetensors")
_HF_WEIGHTS = ("model.safetensors", "pytorch_model.bin", "model.safetensors.index.json",
               "pytorch_model.bin.index.json")

_EXPECTED = (
    "a Hugging Face CLIP directory (config.json + model.safetensors or pytorch_model.bin, "
    "tokenizer vocab.json + merges.txt), an OpenAI/open_clip CLIP checkpoint file (.pt TorchScript "
    "or state dict, .bin, .safetensors), or an open_clip directory (open_clip_pytorch_model.bin or "
    "open_clip_model.safetensors + open_clip_config.json)"
)


# --------------------------------------------------------------------------------------------------
# OpenAI CLIP towers in plain torch (state dict keys as in OpenAI's model.py and open_clip)
# --------------------------------------------------------------------------------------------------


class Bottleneck(nn.Module):
    """ResNet-D bottleneck of CLIP: anti-aliased (avg-pool) strides instead of strided convs."""

    expansion = 4

    def __init__(self, inplanes: int, planes: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu1 = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(planes, planes, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.relu2 = nn.ReLU(inplace=True)
        self.avgpool = nn.AvgPool2d(stride) if stride > 1 else nn.Identity()
        self.conv3 = nn.Conv2d(planes, planes * self.expansion, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(planes * self.expansion)
        self.relu3 = nn.ReLU(inplace=True)
        self.downsample: nn.Sequential | None = None
        if stride > 1 or inplanes != planes * self.expansion:
            self.downsample = nn.Sequential(OrderedDict([
                ("-1", nn.AvgPool2d(stride)),
                ("0", nn.Conv2d(inplanes, planes * self.expansion, 1, stride=1, bias=False)),
                ("1", nn.BatchNorm2d(planes * self.expansion)),
            ]))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x
        out = self.relu1(self.bn1(self.conv1(x)))
        out = self.relu2(self.bn2(self.conv2(out)))
        out = self.avgpool(out)
        out = self.bn3(self.conv3(out))
        if self.downsample is not None:
            identity = self.downsample(x)
        return self.relu3(out + identity)


class AttentionPool2d(nn.Module):
    """CLIP's attention pooling: the mean token attends over the feature map."""

    def __init__(self, spacial_dim: int, embed_dim: int, num_heads: int, output_dim: int) -> None:
        super().__init__()
        self.positional_embedding = nn.Parameter(torch.randn(spacial_dim**2 + 1, embed_dim) / embed_dim**0.5)
        self.k_proj = nn.Linear(embed_dim, embed_dim)
        self.q_proj = nn.Linear(embed_dim, embed_dim)
        self.v_proj = nn.Linear(embed_dim, embed_dim)
        self.c_proj = nn.Linear(embed_dim, output_dim)
        self.num_heads = num_heads

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.flatten(start_dim=2).permute(2, 0, 1)  # NCHW -> (HW)NC
        x = torch.cat([x.mean(dim=0, keepdim=True), x], dim=0)
        x = x + self.positional_embedding[:, None, :].to(x.dtype)
        out, _ = F.multi_head_attention_forward(
            query=x[:1], key=x, value=x, embed_dim_to_check=x.shape[-1], num_heads=self.num_heads,
            q_proj_weight=self.q_proj.weight, k_proj_weight=self.k_proj.weight,
            v_proj_weight=self.v_proj.weight, in_proj_weight=None,
            in_proj_bias=torch.cat([self.q_proj.bias, self.k_proj.bias, self.v_proj.bias]),
            bias_k=None, bias_v=None, add_zero_attn=False, dropout_p=0.0,
            out_proj_weight=self.c_proj.weight, out_proj_bias=self.c_proj.bias,
            use_separate_proj_weight=True, training=self.training, need_weights=False,
        )
        return out.squeeze(0)


class ModifiedResNet(nn.Module):
    """CLIP's image ResNet: 3-conv stem, avg-pool downsampling, attention pooling head."""

    def __init__(self, layers: Sequence[int], output_dim: int, heads: int, input_resolution: int,
                 width: int) -> None:
        super().__init__()
        self.input_resolution = input_resolution
        self.conv1 = nn.Conv2d(3, width // 2, 3, stride=2, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(width // 2)
        self.relu1 = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(width // 2, width // 2, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(width // 2)
        self.relu2 = nn.ReLU(inplace=True)
        self.conv3 = nn.Conv2d(width // 2, width, 3, padding=1, bias=False)
        self.bn3 = nn.BatchNorm2d(width)
        self.relu3 = nn.ReLU(inplace=True)
        self.avgpool = nn.AvgPool2d(2)
        self._inplanes = width
        self.layer1 = self._make_layer(width, layers[0])
        self.layer2 = self._make_layer(width * 2, layers[1], stride=2)
        self.layer3 = self._make_layer(width * 4, layers[2], stride=2)
        self.layer4 = self._make_layer(width * 8, layers[3], stride=2)
        self.attnpool = AttentionPool2d(input_resolution // 32, width * 32, heads, output_dim)

    def _make_layer(self, planes: int, blocks: int, stride: int = 1) -> nn.Sequential:
        mods = [Bottleneck(self._inplanes, planes, stride)]
        self._inplanes = planes * Bottleneck.expansion
        mods += [Bottleneck(self._inplanes, planes) for _ in range(1, blocks)]
        return nn.Sequential(*mods)

    def stem(self, x: torch.Tensor) -> torch.Tensor:
        x = self.relu1(self.bn1(self.conv1(x)))
        x = self.relu2(self.bn2(self.conv2(x)))
        x = self.relu3(self.bn3(self.conv3(x)))
        return self.avgpool(x)

    def features(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Outputs of the stem and of layer1..layer4 (CLIPasso's five conv feature maps)."""
        outs = [self.stem(x.to(self.conv1.weight.dtype))]
        for layer in (self.layer1, self.layer2, self.layer3, self.layer4):
            outs.append(layer(outs[-1]))
        return outs

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.attnpool(self.features(x)[-1])


class QuickGELU(nn.Module):
    """OpenAI's GELU approximation; the released CLIP weights were trained with it."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * torch.sigmoid(1.702 * x)


class ResidualAttentionBlock(nn.Module):
    def __init__(self, width: int, heads: int, quick_gelu: bool) -> None:
        super().__init__()
        self.attn = nn.MultiheadAttention(width, heads)
        self.ln_1 = nn.LayerNorm(width)
        self.mlp = nn.Sequential(OrderedDict([
            ("c_fc", nn.Linear(width, width * 4)),
            ("gelu", QuickGELU() if quick_gelu else nn.GELU()),
            ("c_proj", nn.Linear(width * 4, width)),
        ]))
        self.ln_2 = nn.LayerNorm(width)

    def forward(self, x: torch.Tensor, attn_mask: torch.Tensor | None) -> torch.Tensor:
        h = self.ln_1(x)
        mask = None if attn_mask is None else attn_mask.to(dtype=x.dtype, device=x.device)
        x = x + self.attn(h, h, h, need_weights=False, attn_mask=mask)[0]
        return x + self.mlp(self.ln_2(x))


class Transformer(nn.Module):
    """Sequence-first transformer (L, N, D), as OpenAI's; ``resblocks.N.*`` keys."""

    def __init__(self, width: int, layers: int, heads: int, quick_gelu: bool) -> None:
        super().__init__()
        self.width = width
        self.resblocks = nn.ModuleList(
            [ResidualAttentionBlock(width, heads, quick_gelu) for _ in range(layers)])

    def forward(self, x: torch.Tensor, attn_mask: torch.Tensor | None = None) -> torch.Tensor:
        for block in self.resblocks:
            x = block(x, attn_mask)
        return x


class VisionTransformer(nn.Module):
    """OpenAI's ViT image tower (``visual.conv1``, ``visual.class_embedding``, ``visual.proj``...)."""

    def __init__(self, input_resolution: int, patch_size: int, width: int, layers: int, heads: int,
                 output_dim: int, quick_gelu: bool) -> None:
        super().__init__()
        self.input_resolution = input_resolution
        self.conv1 = nn.Conv2d(3, width, patch_size, stride=patch_size, bias=False)
        scale = width**-0.5
        self.class_embedding = nn.Parameter(scale * torch.randn(width))
        self.positional_embedding = nn.Parameter(
            scale * torch.randn((input_resolution // patch_size) ** 2 + 1, width))
        self.ln_pre = nn.LayerNorm(width)
        self.transformer = Transformer(width, layers, heads, quick_gelu)
        self.ln_post = nn.LayerNorm(width)
        self.proj = nn.Parameter(scale * torch.randn(width, output_dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.conv1(x.to(self.conv1.weight.dtype))
        x = x.reshape(x.shape[0], x.shape[1], -1).permute(0, 2, 1)
        cls = self.class_embedding.to(x.dtype) + torch.zeros(x.shape[0], 1, x.shape[-1], dtype=x.dtype,
                                                             device=x.device)
        x = torch.cat([cls, x], dim=1) + self.positional_embedding.to(x.dtype)
        x = self.ln_pre(x).permute(1, 0, 2)
        x = self.transformer(x).permute(1, 0, 2)
        return self.ln_post(x[:, 0, :]) @ self.proj


@dataclass(frozen=True)
class OpenAIClipConfig:
    """The hyper-parameters OpenAI's ``build_model`` reads off a state dict."""

    embed_dim: int
    image_resolution: int
    vision_layers: tuple[int, ...] | int  # tuple: ResNet blocks per stage; int: ViT depth
    vision_width: int
    vision_patch_size: int | None  # None for ResNets
    vision_heads: int
    context_length: int
    vocab_size: int
    transformer_width: int
    transformer_heads: int
    transformer_layers: int
    quick_gelu: bool = True

    @property
    def is_resnet(self) -> bool:
        return self.vision_patch_size is None


class OpenAICLIP(nn.Module):
    """OpenAI's CLIP (ResNet or ViT image tower + causal text transformer), plain torch."""

    def __init__(self, cfg: OpenAIClipConfig) -> None:
        super().__init__()
        self.cfg = cfg
        if cfg.is_resnet:
            assert isinstance(cfg.vision_layers, tuple)
            self.visual: nn.Module = ModifiedResNet(cfg.vision_layers, cfg.embed_dim, cfg.vision_heads,
                                                    cfg.image_resolution, cfg.vision_width)
        else:
            assert isinstance(cfg.vision_layers, int) and cfg.vision_patch_size is not None
            self.visual = VisionTransformer(cfg.image_resolution, cfg.vision_patch_size, cfg.vision_width,
                                            cfg.vision_layers, cfg.vision_heads, cfg.embed_dim,
                                            cfg.quick_gelu)
        self.transformer = Transformer(cfg.transformer_width, cfg.transformer_layers, cfg.transformer_heads,
                                       cfg.quick_gelu)
        self.token_embedding = nn.Embedding(cfg.vocab_size, cfg.transformer_width)
        self.positional_embedding = nn.Parameter(
            torch.randn(cfg.context_length, cfg.transformer_width) * 0.01)
        self.ln_final = nn.LayerNorm(cfg.transformer_width)
        self.text_projection = nn.Parameter(torch.randn(cfg.transformer_width, cfg.embed_dim)
                                            * cfg.transformer_width**-0.5)
        self.logit_scale = nn.Parameter(torch.tensor(math.log(1 / 0.07)))
        mask = torch.full((cfg.context_length, cfg.context_length), float("-inf")).triu_(1)
        self.register_buffer("attn_mask", mask, persistent=False)
        if cfg.is_resnet:  # OpenAI's initialization of the BN scales, so random models are well-behaved
            for name, param in self.visual.named_parameters():
                if name.endswith("bn3.weight"):
                    nn.init.zeros_(param)

    def forward(self, pixels: torch.Tensor, ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(image, text) embeddings, end of text at the largest token id as OpenAI's (for tracing)."""
        return self.encode_image(pixels), self.encode_text(ids, ids.argmax(dim=-1))

    def encode_image(self, pixels: torch.Tensor) -> torch.Tensor:
        """Unnormalized image embeddings of CLIP-normalized pixels at the input resolution."""
        return self.visual(pixels)

    def encode_text(self, ids: torch.Tensor, eot_index: torch.Tensor) -> torch.Tensor:
        """Unnormalized text embeddings; ``eot_index`` is each row's end-of-text position."""
        x = self.token_embedding(ids) + self.positional_embedding[: ids.shape[1]]
        x = self.transformer(x.permute(1, 0, 2), self.attn_mask[: ids.shape[1], : ids.shape[1]])
        x = self.ln_final(x.permute(1, 0, 2))
        return x[torch.arange(x.shape[0], device=x.device), eot_index] @ self.text_projection


def _layer_count(sd: Mapping[str, torch.Tensor], prefix: str) -> int:
    return len({k[len(prefix):].split(".")[0] for k in sd if k.startswith(prefix)})


def config_from_state_dict(sd: Mapping[str, torch.Tensor], overrides: Mapping[str, Any] | None = None
                           ) -> OpenAIClipConfig:
    """Infer the model configuration from tensor shapes, as OpenAI's ``build_model`` does.

    Heads are not visible in shapes: like OpenAI, assume 64 channels per head unless ``overrides``
    (from an ``open_clip_config.json``) say otherwise.
    """
    ov = dict(overrides or {})
    if any(k.startswith(("text_model.", "vision_model.")) for k in sd):
        raise InputError("these are Hugging Face CLIP weights: pass the directory that holds them with "
                         "their config.json and tokenizer files, not the weight file")
    try:
        if "visual.proj" in sd:  # ViT
            vision_width = sd["visual.conv1.weight"].shape[0]
            vision_layers: tuple[int, ...] | int = sum(
                1 for k in sd if k.startswith("visual.") and k.endswith(".attn.in_proj_weight"))
            patch: int | None = sd["visual.conv1.weight"].shape[-1]
            grid = round((sd["visual.positional_embedding"].shape[0] - 1) ** 0.5)
            image_resolution = patch * grid
            vision_heads = vision_width // ov.get("vision_head_width", 64)
        else:  # ModifiedResNet
            vision_layers = tuple(_layer_count(sd, f"visual.layer{b}.") for b in (1, 2, 3, 4))
            vision_width = sd["visual.layer1.0.conv1.weight"].shape[0]
            n_pos = sd["visual.attnpool.positional_embedding"].shape[0]
            output_width = round((n_pos - 1) ** 0.5)
            if output_width**2 + 1 != n_pos:
                raise InputError(f"visual.attnpool.positional_embedding has {n_pos} rows, not a square + 1")
            image_resolution = output_width * 32
            patch = None
            vision_heads = vision_width * 32 // ov.get("vision_head_width", 64)
        transformer_width = sd["ln_final.weight"].shape[0]
        cfg = OpenAIClipConfig(
            embed_dim=sd["text_projection"].shape[1],
            image_resolution=image_resolution,
            vision_layers=vision_layers,
            vision_width=vision_width,
            vision_patch_size=patch,
            vision_heads=max(1, vision_heads),
            context_length=sd["positional_embedding"].shape[0],
            vocab_size=sd["token_embedding.weight"].shape[0],
            transformer_width=transformer_width,
            transformer_heads=max(1, ov.get("transformer_heads", transformer_width // 64)),
            transformer_layers=_layer_count(sd, "transformer.resblocks."),
            quick_gelu=bool(ov.get("quick_gelu", True)),
        )
    except KeyError as exc:
        raise InputError(f"not an OpenAI/open_clip CLIP state dict: key {exc.args[0]!r} is missing") from None
    if "vision_layers" in ov and tuple(ov["vision_layers"]) != tuple(
            cfg.vision_layers if isinstance(cfg.vision_layers, tuple) else (cfg.vision_layers,)):
        raise InputError(f"open_clip_config.json says vision layers {ov['vision_layers']}, "
                         f"the weights have {cfg.vision_layers}")
    return cfg


def build_openai_clip(sd: Mapping[str, torch.Tensor], overrides: Mapping[str, Any] | None = None
                      ) -> OpenAICLIP:
    """An :class:`OpenAICLIP` with the configuration inferred from ``sd`` and its weights loaded."""
    drop = ("input_resolution", "context_length", "vocab_size", "attn_mask")  # not weights
    sd = {k: v for k, v in sd.items() if k not in drop}
    cfg = config_from_state_dict(sd, overrides)
    model = OpenAICLIP(cfg)
    missing, unexpected = model.load_state_dict({k: v.float() for k, v in sd.items()}, strict=False)
    # BatchNorm's num_batches_tracked is absent from OpenAI's TorchScript state dicts; harmless.
    missing = [k for k in missing if not k.endswith("num_batches_tracked")]
    if missing or unexpected:
        kind = "ResNet" if cfg.is_resnet else "ViT"
        raise InputError(f"CLIP state dict does not match the inferred {kind} "
                         f"model: missing {missing[:5]}, unexpected {list(unexpected)[:5]}")
    return model


def openai_state_dict(model: OpenAICLIP) -> dict[str, torch.Tensor]:
    """The state dict in OpenAI/open_clip key format (what :func:`load_clip` reads back)."""
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


# --------------------------------------------------------------------------------------------------
# The common interface
# --------------------------------------------------------------------------------------------------


class ClipModel:
    """One CLIP model, whatever format it came from; all embeddings are L2-normalized.

    Images are float tensors [B, 3, H, W] in [0, 1] (RGB, already composited over a background);
    the model resizes them (shortest side, bicubic with antialiasing, centre crop) to its input
    size and applies CLIP's normalization itself, differentiably, so that a loss can push
    gradients back into a rendered image. Parameters are frozen and in eval mode.
    """

    def __init__(self, kind: Literal["hf", "openai"], model: nn.Module, *, input_size: int,
                 mean: Sequence[float] = CLIP_MEAN, std: Sequence[float] = CLIP_STD,
                 tokenizer: Any = None, tokenizer_hint: str = "", context_length: int = 77,
                 source: str = "") -> None:
        self.kind = kind
        self.model = model.eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.input_size = int(input_size)
        self.mean = torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1)
        self.std = torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1)
        self.tokenizer = tokenizer
        self._tokenizer_hint = tokenizer_hint
        self.context_length = context_length
        self.source = source

    # ------------------------------------------------------------------ properties
    @property
    def device(self) -> torch.device:
        return next(self.model.parameters()).device

    @property
    def is_resnet(self) -> bool:
        return self.kind == "openai" and isinstance(self.model.visual, ModifiedResNet)  # type: ignore[union-attr]

    @property
    def has_text(self) -> bool:
        """Whether :meth:`encode_text` can run (a tokenizer was found)."""
        return self.tokenizer is not None

    def to(self, device: str | torch.device) -> ClipModel:
        self.model.to(device)
        return self

    def __repr__(self) -> str:
        return f"ClipModel(kind={self.kind!r}, resnet={self.is_resnet}, input_size={self.input_size}, " \
               f"source={self.source!r})"

    # ------------------------------------------------------------------ images
    def preprocess(self, images: torch.Tensor) -> torch.Tensor:
        """[B, 3, H, W] in [0, 1] → CLIP-normalized [B, 3, S, S] (differentiable)."""
        if not isinstance(images, torch.Tensor) or images.ndim != 4 or images.shape[1] != 3:
            shape = tuple(images.shape) if isinstance(images, torch.Tensor) else type(images).__name__
            raise InputError(f"CLIP expects images as a float tensor [B, 3, H, W] in [0, 1], got {shape}")
        if not images.is_floating_point():
            raise InputError(f"CLIP expects float images in [0, 1], got dtype {images.dtype}")
        x = images.to(device=self.device, dtype=torch.float32)
        s = self.input_size
        h, w = x.shape[-2:]
        if (h, w) != (s, s):
            scale = s / min(h, w)
            nh, nw = max(s, round(h * scale)), max(s, round(w * scale))
            if (nh, nw) != (h, w):
                x = F.interpolate(x, size=(nh, nw), mode="bicubic", align_corners=False, antialias=True)
            top, left = (nh - s) // 2, (nw - s) // 2
            x = x[..., top:top + s, left:left + s]
        return (x - self.mean.to(x.device)) / self.std.to(x.device)

    def encode_image(self, images: torch.Tensor) -> torch.Tensor:
        """L2-normalized image embeddings [B, D]."""
        pixels = self.preprocess(images)
        if self.kind == "hf":
            out = self.model.get_image_features(pixel_values=pixels)
            feats = out if isinstance(out, torch.Tensor) else out.pooler_output
        else:
            feats = self.model.encode_image(pixels)
        return F.normalize(feats.float(), dim=-1)

    def conv_features(self, images: torch.Tensor) -> list[torch.Tensor]:
        """[layer2 output, layer3 output] of the ResNet image tower (the paper's layers 3 and 4).

        These are the feature maps CLIPasso's conv loss compares (its layer weights 0,0,1,1,0 over
        stem, layer1..layer4).
        """
        if not self.is_resnet:
            raise InputError("conv_features needs a ResNet CLIP (RN50/RN101 OpenAI or open_clip "
                             f"checkpoint); {self.source or 'this model'} is a ViT")
        feats = self.model.visual.features(self.preprocess(images))  # type: ignore[union-attr]
        return [feats[2], feats[3]]

    # ------------------------------------------------------------------ text
    def _tokenize(self, texts: Sequence[str]) -> tuple[torch.Tensor, torch.Tensor | None]:
        if self.tokenizer is None:
            raise ModelNotFoundError(self._tokenizer_hint or f"no CLIP tokenizer for {self.source}")
        if isinstance(texts, str) or not all(isinstance(t, str) for t in texts) or len(texts) == 0:
            raise InputError("CLIP text input must be a non-empty list of strings")
        enc = self.tokenizer(list(texts), padding="max_length" if self.kind == "openai" else True,
                             truncation=True, max_length=self.context_length, return_tensors="pt")
        ids = enc["input_ids"].to(self.device)
        return ids, enc.get("attention_mask")

    def encode_text(self, texts: Sequence[str]) -> torch.Tensor:
        """L2-normalized text embeddings [T, D]."""
        ids, mask = self._tokenize(texts)
        with torch.no_grad():
            if self.kind == "hf":
                out = self.model.get_text_features(
                    input_ids=ids, attention_mask=None if mask is None else mask.to(self.device))
                feats = out if isinstance(out, torch.Tensor) else out.pooler_output
            else:
                eos = self.tokenizer.eos_token_id
                hit = ids == eos
                if not bool(hit.any(dim=1).all()):
                    raise InputError("the CLIP tokenizer produced a sequence without an end-of-text token")
                eot = hit.int().argmax(dim=1)  # first end-of-text (the pad token may equal it)
                feats = self.model.encode_text(ids, eot)
        return F.normalize(feats.float(), dim=-1)

    # ------------------------------------------------------------------ similarities
    def image_text_similarity(self, images: torch.Tensor, texts: Sequence[str]) -> torch.Tensor:
        """Cosine similarities [B, T] between every image and every text."""
        return self.encode_image(images) @ self.encode_text(texts).T

    def image_image_similarity(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        """Cosine similarities [A, B] between every image of ``a`` and every image of ``b``."""
        return self.encode_image(a) @ self.encode_image(b).T


# --------------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------------


def _offline() -> None:
    # Belt and braces: every from_pretrained call also passes local_files_only=True.
    os.environ["HF_HUB_OFFLINE"] = "1"
    os.environ["TRANSFORMERS_OFFLINE"] = "1"


def _is_hf_clip_dir(path: Path) -> bool:
    cfg = path / "config.json"
    if not cfg.is_file():
        return False
    try:
        data = json.loads(cfg.read_text())
    except (OSError, ValueError):
        return False
    return data.get("model_type") == "clip" or "CLIPModel" in data.get("architectures", [])


OPENAI_BPE = "bpe_simple_vocab_16e6.txt.gz"  # the merges file OpenAI's clip and open_clip ship


def _tokenizer_from_openai_bpe(gz: Path) -> Any:
    """A CLIPTokenizer from OpenAI's gzipped merges list, built the way OpenAI's SimpleTokenizer is.

    (Written out as vocab.json + merges.txt in a temporary folder, so that every transformers
    version can read it.)
    """
    import gzip
    import tempfile

    from transformers import CLIPTokenizer

    with gzip.open(gz, "rt", encoding="utf-8") as fh:
        merges = fh.read().split("\n")[1:49152 - 256 - 2 + 1]
    merges = [m for m in merges if len(m.split()) == 2]
    chars = list(_bytes_to_unicode().values())
    vocab = chars + [c + "</w>" for c in chars] + ["".join(m.split()) for m in merges]
    vocab += ["<|startoftext|>", "<|endoftext|>"]
    with tempfile.TemporaryDirectory() as tmp:
        ids = {t: i for i, t in enumerate(vocab)}
        (Path(tmp) / "vocab.json").write_text(json.dumps(ids, ensure_ascii=False))
        (Path(tmp) / "merges.txt").write_text("#version: 0.2\n" + "\n".join(merges) + "\n")
        return CLIPTokenizer.from_pretrained(tmp, local_files_only=True)


def _find_tokenizer(dirs: Sequence[Path]) -> tuple[Any, str]:
    """A CLIPTokenizer from the first dir with vocab.json + merges.txt, tokenizer.json or OpenAI's
    bpe_simple_vocab_16e6.txt.gz; else (None, a message naming what is missing)."""
    from transformers import CLIPTokenizer

    tried = []
    for d in dirs:
        tried.append(str(d))
        bpe = (d / "vocab.json").is_file() and (d / "merges.txt").is_file()
        try:
            if (d / "tokenizer.json").is_file() or bpe:
                return CLIPTokenizer.from_pretrained(str(d), local_files_only=True), ""
            if (d / OPENAI_BPE).is_file():
                return _tokenizer_from_openai_bpe(d / OPENAI_BPE), ""
        except (OSError, ValueError, EOFError) as exc:
            return None, f"the CLIP tokenizer in {d} cannot be read: {exc}"
    return None, ("no CLIP tokenizer for the text encoder: put vocab.json and merges.txt (a Hugging "
                  f"Face CLIP tokenizer, e.g. from openai/clip-vit-base-patch32) or OpenAI's {OPENAI_BPE} "
                  "in one of " + ", ".join(tried))


def _load_hf(path: Path | str) -> ClipModel:
    _offline()
    from transformers import CLIPModel

    try:
        model = CLIPModel.from_pretrained(str(path), local_files_only=True)
    except (OSError, ValueError) as exc:
        raise ModelNotFoundError(f"cannot load the Hugging Face CLIP model at {path}: expected config.json "
                                 f"and model.safetensors or pytorch_model.bin ({str(exc).splitlines()[0]})"
                                 ) from None
    model = model.float()
    mean, std, size = CLIP_MEAN, CLIP_STD, int(model.config.vision_config.image_size)
    pdir = Path(path) if Path(path).is_dir() else None
    if pdir is not None and (pdir / "preprocessor_config.json").is_file():
        try:
            pc = json.loads((pdir / "preprocessor_config.json").read_text())
            mean = tuple(pc.get("image_mean", mean))
            std = tuple(pc.get("image_std", std))
            crop = pc.get("crop_size", size)
            size = int(crop["height"] if isinstance(crop, dict) else crop)
        except (OSError, ValueError, KeyError, TypeError):
            pass
    if pdir is not None:
        tok, hint = _find_tokenizer([pdir, pdir / "tokenizer"])
    else:
        from transformers import CLIPTokenizer

        try:
            tok, hint = CLIPTokenizer.from_pretrained(str(path), local_files_only=True), ""
        except (OSError, ValueError):
            tok, hint = None, f"no CLIP tokenizer files (vocab.json, merges.txt) cached for {path}"
    return ClipModel("hf", model, input_size=size, mean=mean, std=std, tokenizer=tok, tokenizer_hint=hint,
                     context_length=int(model.config.text_config.max_position_embeddings), source=str(path))


def _read_checkpoint(file: Path) -> dict[str, torch.Tensor]:
    """State dict from a TorchScript archive, a torch.save file or a safetensors file."""
    if file.suffix == ".safetensors":
        from safetensors.torch import load_file

        try:
            return load_file(str(file), device="cpu")
        except Exception as exc:  # safetensors raises its own error types
            raise InputError(f"cannot read the safetensors file {file}: {exc}") from None
    obj: Any = None
    if zipfile.is_zipfile(file):
        with zipfile.ZipFile(file) as zf:
            scripted = any(n.endswith("constants.pkl") or "/code/" in n for n in zf.namelist())
        if scripted:
            try:
                obj = torch.jit.load(str(file), map_location="cpu").state_dict()
            except RuntimeError as exc:
                raise InputError(f"cannot read the TorchScript CLIP checkpoint {file}: {exc}") from None
    if obj is None:
        try:
            obj = torch.load(str(file), map_location="cpu", weights_only=True)
        except Exception as exc:  # pickle / zip errors of every kind
            raise InputError(f"cannot read the CLIP checkpoint {file}: {str(exc).splitlines()[0]}") from None
    for key in ("state_dict", "model"):
        if isinstance(obj, dict) and key in obj and isinstance(obj[key], dict):
            obj = obj[key]
    if not isinstance(obj, dict) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise InputError(f"{file} holds no CLIP state dict")
    if all(k.startswith("module.") for k in obj):
        obj = {k[len("module."):]: v for k, v in obj.items()}
    return obj


def _open_clip_overrides(cfg_file: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """Model overrides and preprocessing settings from an ``open_clip_config.json``."""
    try:
        data = json.loads(cfg_file.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read {cfg_file}: {exc}") from None
    model_cfg = data.get("model_cfg", data)
    vision, text = model_cfg.get("vision_cfg", {}), model_cfg.get("text_cfg", {})
    ov: dict[str, Any] = {}
    if "quick_gelu" in model_cfg:
        ov["quick_gelu"] = bool(model_cfg["quick_gelu"])
    if "heads" in text:
        ov["transformer_heads"] = int(text["heads"])
    if "head_width" in vision:
        ov["vision_head_width"] = int(vision["head_width"])
    if isinstance(vision.get("layers"), list):
        ov["vision_layers"] = [int(v) for v in vision["layers"]]
    pre = data.get("preprocess_cfg", {})
    return ov, pre


def _load_openai(file: Path, cfg_file: Path | None) -> ClipModel:
    ov, pre = _open_clip_overrides(cfg_file) if cfg_file is not None else ({}, {})
    model = build_openai_clip(_read_checkpoint(file), ov)
    _offline()
    base = file.parent
    tok, hint = _find_tokenizer([base / "tokenizer", base])
    return ClipModel("openai", model, input_size=model.cfg.image_resolution,
                     mean=tuple(pre.get("mean", CLIP_MEAN)), std=tuple(pre.get("std", CLIP_STD)),
                     tokenizer=tok, tokenizer_hint=hint, context_length=model.cfg.context_length,
                     source=str(file))


def load_clip(path: str | os.PathLike[str], device: str | torch.device = "cpu") -> ClipModel:
    """Load a CLIP model from a local path, never downloading.

    ``path`` is a Hugging Face CLIP directory (ViT-B/32 etc.), an OpenAI/open_clip checkpoint file
    of a ResNet (or ViT) CLIP (``.pt`` TorchScript or state dict, ``.bin``, ``.safetensors``), or an
    open_clip directory (``open_clip_pytorch_model.bin`` / ``open_clip_model.safetensors`` +
    ``open_clip_config.json``). A text tokenizer for the OpenAI formats is a Hugging Face CLIP
    tokenizer (vocab.json + merges.txt) in ``tokenizer/`` beside the checkpoint or in the same folder;
    without one, images still work and :meth:`ClipModel.encode_text` raises ModelNotFoundError.
    A string that is not a path but looks like a hub id (``openai/clip-vit-base-patch32``) is looked
    up in the local Hugging Face cache only.
    """
    p = Path(path).expanduser()
    if not p.exists():
        text = str(path)
        if "/" in text and not text.startswith(("/", ".", "~")) and text.count("/") == 1:
            try:
                return _load_hf(text).to(device)
            except ModelNotFoundError:
                pass
        raise ModelNotFoundError(f"CLIP model not found at {path}: expected {_EXPECTED}")
    if p.is_dir():
        if _is_hf_clip_dir(p):
            if not any((p / w).is_file() for w in _HF_WEIGHTS):
                raise ModelNotFoundError(f"the Hugging Face CLIP directory {p} has config.json but no "
                                         "weights: expected model.safetensors or pytorch_model.bin")
            return _load_hf(p).to(device)
        cfg_file = p / "open_clip_config.json"
        for name in _OPEN_CLIP_WEIGHTS:
            if (p / name).is_file():
                return _load_openai(p / name, cfg_file if cfg_file.is_file() else None).to(device)
        ckpts = sorted(f for f in p.iterdir() if f.is_file() and f.suffix in _CHECKPOINT_SUFFIXES)
        if len(ckpts) == 1:
            return _load_openai(ckpts[0], cfg_file if cfg_file.is_file() else None).to(device)
        found = ", ".join(sorted(f.name for f in p.iterdir())[:8]) or "nothing"
        raise ModelNotFoundError(f"no CLIP weights recognized in {p} (found: {found}); expected {_EXPECTED}")
    if p.suffix not in _CHECKPOINT_SUFFIXES:
        raise ModelNotFoundError(f"{p} is not a CLIP checkpoint (suffix {p.suffix or 'none'}); "
                                 f"expected {_EXPECTED}")
    cfg_file = p.parent / "open_clip_config.json"
    return _load_openai(p, cfg_file if cfg_file.is_file() else None).to(device)


# --------------------------------------------------------------------------------------------------
# Tiny random models, built in code (for tests: no weights can be downloaded)
# --------------------------------------------------------------------------------------------------


def _bytes_to_unicode() -> dict[int, str]:
    """GPT-2/CLIP's reversible byte → printable character table."""
    bs = (list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1))
          + list(range(ord("®"), 256)))
    cs = bs[:]
    n = 0
    for b in range(256):
        if b not in bs:
            bs.append(b)
            cs.append(256 + n)
            n += 1
    return dict(zip(bs, map(chr, cs), strict=True))


def write_clip_tokenizer(directory: str | os.PathLike[str],
                         words: Sequence[str] = ("a", "cat", "dog", "clipart", "reading", "book")) -> Path:
    """Write a small but real CLIP BPE tokenizer (vocab.json + merges.txt) into ``directory``.

    Every byte is in the vocabulary (so any text tokenizes), plus whole-word tokens for ``words``
    built by merges; ids: bytes 0-255, bytes + ``</w>`` 256-511, merges, then the two specials.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    chars = list(_bytes_to_unicode().values())
    vocab = chars + [c + "</w>" for c in chars]
    merges: list[str] = []
    for w in words:
        parts = list(w[:-1]) + [w[-1] + "</w>"]
        while len(parts) > 1:
            pair = f"{parts[0]} {parts[1]}"
            merged = parts[0] + parts[1]
            if pair not in merges:
                merges.append(pair)
                vocab.append(merged)
            parts = [merged] + parts[2:]
    vocab += ["<|startoftext|>", "<|endoftext|>"]
    (d / "vocab.json").write_text(json.dumps({t: i for i, t in enumerate(vocab)}, ensure_ascii=False))
    (d / "merges.txt").write_text("#version: 0.2\n" + "\n".join(merges) + "\n")
    return d


def tiny_openai_config(resnet: bool = True, *, image_resolution: int = 64, vocab_size: int = 600,
                       context_length: int = 16) -> OpenAIClipConfig:
    """A tiny ResNet (width 8, one block per stage) or ViT CLIP config with 64-wide text."""
    return OpenAIClipConfig(
        embed_dim=32, image_resolution=image_resolution,
        vision_layers=(1, 1, 1, 1) if resnet else 2, vision_width=8 if resnet else 64,
        vision_patch_size=None if resnet else 16, vision_heads=4 if resnet else 1,
        context_length=context_length, vocab_size=vocab_size, transformer_width=64,
        transformer_heads=1, transformer_layers=2)


def random_openai_clip(cfg: OpenAIClipConfig | None = None, seed: int = 0) -> OpenAICLIP:
    """An :class:`OpenAICLIP` with random weights and random BatchNorm statistics."""
    cfg = cfg or tiny_openai_config()
    gen = torch.Generator().manual_seed(seed)
    model = OpenAICLIP(cfg)
    with torch.no_grad():
        for name, t in model.state_dict().items():
            if not t.is_floating_point() or name == "attn_mask":
                continue
            if name.endswith("running_var") or (name.endswith(".weight") and ".bn" in f".{name}"):
                t.copy_(0.5 + torch.rand(t.shape, generator=gen))
            elif name.endswith("logit_scale"):
                continue
            else:
                t.copy_(torch.randn(t.shape, generator=gen) * (0.02 if t.ndim < 2 else t.shape[-1] ** -0.5))
    return model.eval()
