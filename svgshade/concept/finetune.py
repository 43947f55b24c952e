"""Custom Diffusion concept fine-tuning (stage 1 of the paper), on diffusers.

Only the cross-attention key/value projections of the UNet (``attn2`` to_k / to_v) and the
embedding of one new token V* are trained; everything else stays frozen, so the learned delta is
small and the model keeps its ability to follow new prompts. The delta is saved in diffusers' own
formats (Custom Diffusion attention processors + a textual-inversion embedding) so that a plain
diffusers pipeline can use the concept without svgshade.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, ModelNotFoundError
from ..fileio import atomic_write
from ..fileio import atomic_write_json as _atomic_write_json

ATTN_WEIGHTS = "pytorch_custom_diffusion_weights.bin"
EMBED_WEIGHTS = "learned_embeds.safetensors"
CONCEPT_JSON = "concept.json"
DEFAULT_TOKEN = "<new1>"
DEFAULT_INIT_TOKEN = "ktn"  # Custom Diffusion's rarely used initializer token
TRAIN_PROMPT = "A clipart of {token}"


@dataclass
class FinetuneConfig:
    """Options of the Custom Diffusion recipe (defaults from its diffusers example)."""

    steps: int = 250
    lr: float = 1e-5
    batch_size: int = 1
    token: str = DEFAULT_TOKEN
    init_token: str = DEFAULT_INIT_TOKEN
    prompt: str = TRAIN_PROMPT
    image_size: int = 512
    flip_p: float = 0.5
    scale_range: tuple[float, float] = (0.8, 1.2)
    seed: int = 0
    gradient_checkpointing: bool = True
    max_grad_norm: float = 1.0
    progress: bool = True

    def validate(self) -> None:
        if self.steps < 1:
            raise InputError(f"finetune steps must be >= 1, got {self.steps}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise InputError(f"learning rate must be a positive number, got {self.lr}")
        if self.batch_size < 1:
            raise InputError(f"batch size must be >= 1, got {self.batch_size}")
        if self.image_size < 8 or self.image_size % 8:
            raise InputError(f"image size must be a positive multiple of 8, got {self.image_size}")
        lo, hi = self.scale_range
        if not (0 < lo <= hi):
            raise InputError(f"scale range must satisfy 0 < low <= high, got {self.scale_range}")
        if "{token}" not in self.prompt:
            raise InputError("the training prompt must contain '{token}'")


@dataclass
class FinetuneResult:
    concept_dir: Path
    losses: list[float] = field(default_factory=list)
    seconds: float = 0.0
    token_id: int = -1
    models: dict[str, Any] | None = None  # the trained modules (for inspection; drop to free memory)


def pick_device(device: str | None = None) -> str:
    """CUDA when there is a GPU, else the CPU (``device`` overrides)."""
    import torch

    if device:
        if device.startswith("cuda") and not torch.cuda.is_available():
            raise InputError(f"device {device!r} was asked for but CUDA is not available")
        return device
    return "cuda" if torch.cuda.is_available() else "cpu"


def half_dtype(device: str) -> Any:
    """bf16 where the GPU supports it, else fp16; fp32 on the CPU."""
    import torch

    if not device.startswith("cuda"):
        return torch.float32
    return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16


def install_custom_diffusion(unet: Any) -> list[Any]:
    """Give every ``attn2`` a trainable K/V copy (Custom Diffusion processors); return its params.

    The processors start from the frozen to_k / to_v weights, so the model's output is unchanged
    before training; self-attention layers get weightless processors (diffusers' save format
    records them as empty entries, which its loader needs).
    """
    import torch
    from diffusers.models.attention_processor import (
        CustomDiffusionAttnProcessor,
        CustomDiffusionAttnProcessor2_0,
    )

    cls = CustomDiffusionAttnProcessor2_0 if hasattr(torch.nn.functional, "scaled_dot_product_attention") \
        else CustomDiffusionAttnProcessor
    procs: dict[str, Any] = {}
    params: list[Any] = []
    for name in unet.attn_processors:
        attn = unet.get_submodule(name[: -len(".processor")])
        if name.endswith("attn2.processor"):
            proc = cls(train_kv=True, train_q_out=False, hidden_size=attn.to_k.out_features,
                       cross_attention_dim=attn.to_k.in_features)
            with torch.no_grad():
                proc.to_k_custom_diffusion.weight.copy_(attn.to_k.weight.float())
                proc.to_v_custom_diffusion.weight.copy_(attn.to_v.weight.float())
            proc.to(device=attn.to_k.weight.device, dtype=torch.float32)
            params += list(proc.parameters())
        else:
            proc = cls(train_kv=False, train_q_out=False, hidden_size=None, cross_attention_dim=None)
        procs[name] = proc
    unet.set_attn_processor(procs)
    return params


def add_token(tokenizer: Any, text_encoder: Any, token: str, init_token: str) -> int:
    """Add V* to the tokenizer, initialise its embedding from ``init_token``; return its id."""
    import torch

    if tokenizer.add_tokens(token) == 0:
        raise InputError(f"token {token!r} is already in the tokenizer; pick another with --token")
    init_ids = tokenizer.encode(init_token, add_special_tokens=False)
    if not init_ids:
        raise InputError(f"initializer token {init_token!r} encodes to nothing")
    token_id = tokenizer.convert_tokens_to_ids(token)
    try:
        text_encoder.resize_token_embeddings(len(tokenizer), mean_resizing=False)
    except TypeError:  # older transformers
        text_encoder.resize_token_embeddings(len(tokenizer))
    emb = text_encoder.get_input_embeddings().weight
    with torch.no_grad():
        # A multi-piece initializer averages its pieces (Custom Diffusion requires one piece).
        emb[token_id] = emb[init_ids].mean(dim=0)
    return token_id


def _to_uint8_rgb(image: Any) -> np.ndarray:
    """Any [H, W, 3|4] float/uint8 array or tensor -> uint8 RGB composited on white."""
    if hasattr(image, "detach"):
        image = image.detach().cpu().numpy()
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise InputError(f"exemplar image must be [H, W, 3|4], got shape {arr.shape}")
    arr = arr.astype(np.float32)
    if arr.max() > 1.0 + 1e-6:
        arr = arr / 255.0
    if arr.shape[2] == 4:
        a = arr[..., 3:4]
        arr = arr[..., :3] * a + (1.0 - a)
    return (np.clip(arr, 0, 1) * 255 + 0.5).astype(np.uint8)


def render_exemplar(exemplar: Any, size: int = 512) -> np.ndarray:
    """The training image: a Scene (or SVG path) rendered by svgshade at size² on white; arrays pass."""
    if isinstance(exemplar, (str, os.PathLike)):
        p = Path(exemplar)
        if p.suffix.lower() in (".png", ".jpg", ".jpeg", ".webp"):
            from PIL import Image

            try:
                with Image.open(p) as im:
                    exemplar = np.asarray(im.convert("RGBA"))
            except OSError as exc:
                raise InputError(f"cannot read exemplar image {p}: {exc}") from exc
        else:
            import svgshade

            exemplar = svgshade.load_svg(p)
    if isinstance(exemplar, np.ndarray) or hasattr(exemplar, "detach"):
        rgb = _to_uint8_rgb(exemplar)
        if rgb.shape[:2] != (size, size):
            from PIL import Image

            rgb = np.asarray(Image.fromarray(rgb).resize((size, size), Image.LANCZOS))
        return rgb
    import torch

    import svgshade
    from svgshade.errors import RenderError

    with torch.no_grad():
        try:
            img = svgshade.render(exemplar, size, size, background="white")
        except RenderError:  # no OpenGL 4.3 context: the numpy reference twin gives the same image
            img = svgshade.render(exemplar, size, size, background="white", backend="reference")
    return _to_uint8_rgb(img)


def augment(rgb: np.ndarray, rng: np.random.Generator, flip_p: float,
            scale_range: tuple[float, float]) -> np.ndarray:
    """Light augmentation: random horizontal flip and random scale (shrink onto white or crop)."""
    from PIL import Image

    h, w = rgb.shape[:2]
    out = rgb[:, ::-1] if rng.random() < flip_p else rgb
    s = float(rng.uniform(*scale_range))
    if abs(s - 1.0) < 1e-3:
        return np.ascontiguousarray(out)
    nh, nw = max(1, round(h * s)), max(1, round(w * s))
    scaled = np.asarray(Image.fromarray(np.ascontiguousarray(out)).resize((nw, nh), Image.BICUBIC))
    if s < 1.0:
        canvas = np.full_like(rgb, 255)
        y, x = int(rng.integers(0, h - nh + 1)), int(rng.integers(0, w - nw + 1))
        canvas[y:y + nh, x:x + nw] = scaled
        return canvas
    y, x = int(rng.integers(0, nh - h + 1)), int(rng.integers(0, nw - w + 1))
    return np.ascontiguousarray(scaled[y:y + h, x:x + w])


def atomic_write_json(path: Path, data: Any) -> None:
    """Sorted keys: the manifest compares these files by content."""
    _atomic_write_json(path, data, sort_keys=True)


def save_concept(concept_dir: str | Path, unet: Any, text_encoder: Any, token: str, token_id: int,
                 meta: dict[str, Any]) -> Path:
    """Save the delta: attention processors (``unet.save_attn_procs`` .bin layout) + V* embedding.

    The pickle (.bin) layout is used for the processors because diffusers' safetensors variant drops
    the empty self-attention entries that ``load_attn_procs`` needs to count the layers.
    """
    import torch
    from safetensors.torch import save_file

    concept_dir = Path(concept_dir)
    concept_dir.mkdir(parents=True, exist_ok=True)
    state = unet._get_custom_diffusion_state_dict()
    state = {k: (v.detach().to("cpu", torch.float32).clone() if isinstance(v, torch.Tensor) else v)
             for k, v in state.items()}
    atomic_write(concept_dir / ATTN_WEIGHTS, lambda tmp: torch.save(state, tmp))
    vec = text_encoder.get_input_embeddings().weight[token_id].detach().to("cpu", torch.float32).clone()
    atomic_write(concept_dir / EMBED_WEIGHTS, lambda tmp: save_file({token: vec}, tmp))
    atomic_write_json(concept_dir / CONCEPT_JSON, {**meta, "token": token})
    return concept_dir


def read_concept_meta(concept_dir: str | Path) -> dict[str, Any]:
    """The concept's metadata; raises ModelNotFoundError when the folder is not a saved concept."""
    concept_dir = Path(concept_dir)
    missing = [n for n in (ATTN_WEIGHTS, EMBED_WEIGHTS, CONCEPT_JSON) if not (concept_dir / n).is_file()]
    if missing:
        raise ModelNotFoundError(
            f"{concept_dir} is not a saved svgshade concept (missing {', '.join(missing)}); "
            f"run `svgshade finetune` to make one")
    try:
        return json.loads((concept_dir / CONCEPT_JSON).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ModelNotFoundError(f"cannot read {concept_dir / CONCEPT_JSON}: {exc}") from exc


def load_concept(pipe: Any, concept_dir: str | Path) -> str:
    """Load a saved concept into a diffusers pipeline the plain-diffusers way; return V*'s text.

    Note: in diffusers 0.43 ``unet.load_attn_procs`` only installs the processors when it is given
    ``_pipeline=pipe``; without it, it silently does nothing, so we pass it and check the result.
    """
    import torch
    from diffusers.models.attention_processor import CustomDiffusionAttnProcessor

    meta = read_concept_meta(concept_dir)
    token = str(meta["token"])
    try:
        try:
            pipe.unet.load_attn_procs(str(concept_dir), weight_name=ATTN_WEIGHTS, _pipeline=pipe)
        except TypeError:  # a diffusers without the _pipeline argument installs them directly
            pipe.unet.load_attn_procs(str(concept_dir), weight_name=ATTN_WEIGHTS)
    except (RuntimeError, KeyError, ValueError) as exc:  # shapes/names of another base model
        raise InputError(f"the concept in {concept_dir} does not fit this Stable Diffusion model "
                         f"(trained on {meta.get('base_model', {}).get('path', '?')}): "
                         f"{str(exc).splitlines()[0]}") from exc
    if not any(isinstance(p, CustomDiffusionAttnProcessor) for p in pipe.unet.attn_processors.values()):
        state = torch.load(Path(concept_dir) / ATTN_WEIGHTS, map_location="cpu", weights_only=True)
        pipe.unet.set_attn_processor(pipe.unet._process_custom_diffusion(state))
        pipe.unet.to(device=pipe.unet.device, dtype=pipe.unet.dtype)
    for name, proc in pipe.unet.attn_processors.items():  # diffusers sizes them from the file
        attn = pipe.unet.get_submodule(name[: -len(".processor")])
        k = getattr(proc, "to_k_custom_diffusion", None)
        if k is not None and k.weight.shape != attn.to_k.weight.shape:
            raise InputError(f"the concept in {concept_dir} does not fit this Stable Diffusion model: "
                             f"{name} K is {tuple(k.weight.shape)}, the model's is "
                             f"{tuple(attn.to_k.weight.shape)}")
    try:
        pipe.load_textual_inversion(str(concept_dir), weight_name=EMBED_WEIGHTS, token=token)
    except ValueError as exc:
        raise InputError(f"cannot load the concept token from {concept_dir}: {exc}") from exc
    return token


def _trainable(unet: Any, vae: Any, text_encoder: Any, token_id: int, device: str, dtype: Any,
               cfg: FinetuneConfig) -> tuple[list[Any], Any, Any, Any]:
    """Freeze and place the models, install the K/V processors; the trained params and V*'s row mask."""
    import torch

    for m in (unet, vae, text_encoder):
        m.requires_grad_(False)
    for m in (vae, unet):
        m.to(device) if dtype == torch.float32 else m.to(device, dtype=dtype)
    text_encoder.to(device)  # fp32: the V* row trains
    kv_params = install_custom_diffusion(unet)
    emb = text_encoder.get_input_embeddings().weight
    emb.requires_grad_(True)
    frozen_emb = emb.detach().clone()
    keep = torch.ones(emb.shape[0], dtype=torch.bool, device=emb.device)
    keep[token_id] = False
    if cfg.gradient_checkpointing:
        unet.enable_gradient_checkpointing()
        (getattr(text_encoder, "activation_checkpointing_enable", None)
         or text_encoder.gradient_checkpointing_enable)()
    unet.train()
    text_encoder.train()
    return kv_params, emb, frozen_emb, keep


def _concept_meta(base_model: Any, cfg: FinetuneConfig, losses: list[float], prompt: str,
                  device: str) -> dict[str, Any]:
    """The concept.json record: base model, config, losses and the weight file layout."""
    meta = {
        "base_model": base_model,
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()
                   if k != "progress"},
        "losses": losses,
        "init_token": cfg.init_token,
        "train_prompt": prompt,
        "device": device,
        "format": {"attn_procs": ATTN_WEIGHTS, "textual_inversion": EMBED_WEIGHTS},
    }
    return meta


def finetune(exemplar: Any, sd_model: str | Path | None, out_dir: str | Path,
             config: FinetuneConfig | None = None, *, device: str | None = None) -> FinetuneResult:
    """Teach the model the exemplar's look as V*; save the concept delta under ``out_dir``.

    ``exemplar`` is a Scene, an SVG path, or an already rendered [H, W, 3|4] image.
    """
    import torch
    import torch.nn.functional as F
    from diffusers import DDPMScheduler
    from tqdm.auto import tqdm

    from .models import load_sd_components, model_identity

    cfg = config or FinetuneConfig()
    cfg.validate()
    device = pick_device(device)
    t0 = time.perf_counter()
    rgb = render_exemplar(exemplar, cfg.image_size)

    comps = load_sd_components(sd_model)
    tokenizer, text_encoder = comps["tokenizer"], comps["text_encoder"]
    unet, vae = comps["unet"], comps["vae"]
    noise_sched = DDPMScheduler.from_config(comps["scheduler"].config)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    gen = torch.Generator(device="cpu").manual_seed(cfg.seed)

    token_id = add_token(tokenizer, text_encoder, cfg.token, cfg.init_token)
    dtype = half_dtype(device)
    kv_params, emb, frozen_emb, keep = _trainable(unet, vae, text_encoder, token_id, device, dtype, cfg)

    opt = torch.optim.AdamW([{"params": kv_params}, {"params": [emb]}], lr=cfg.lr,
                            betas=(0.9, 0.999), weight_decay=1e-2, eps=1e-8)
    prompt = cfg.prompt.format(token=cfg.token)
    ids = tokenizer(prompt, padding="max_length", truncation=True, max_length=tokenizer.model_max_length,
                    return_tensors="pt").input_ids.to(device)
    ids = ids.repeat(cfg.batch_size, 1)
    scaling = float(getattr(vae.config, "scaling_factor", 0.18215))
    pred_type = noise_sched.config.prediction_type
    # fp16 gradients through the frozen UNet can underflow: scale them (bf16 and fp32 need not).
    scaler = torch.amp.GradScaler("cuda", enabled=dtype == torch.float16)
    losses: list[float] = []
    bar = tqdm(range(cfg.steps), desc="finetune", unit="step", disable=not cfg.progress)
    for _ in bar:
        batch = np.stack([augment(rgb, rng, cfg.flip_p, cfg.scale_range) for _ in range(cfg.batch_size)])
        pixels = torch.from_numpy(batch).permute(0, 3, 1, 2).float().div(127.5).sub(1.0)
        pixels = pixels.to(device, dtype=dtype)
        with torch.no_grad():
            dist = vae.encode(pixels).latent_dist
            eps = torch.randn(dist.mean.shape, generator=gen).to(device, dtype=dist.mean.dtype)
            latents = (dist.mean + dist.std * eps) * scaling
        noise = torch.randn(latents.shape, generator=gen).to(device, dtype=latents.dtype)
        t = torch.randint(0, noise_sched.config.num_train_timesteps, (cfg.batch_size,), generator=gen)
        t = t.to(device)
        noisy = noise_sched.add_noise(latents, noise, t)
        hidden = text_encoder(ids)[0].to(dtype)
        pred = unet(noisy, t, hidden).sample
        if pred_type == "v_prediction":
            target = noise_sched.get_velocity(latents, noise, t)
        else:
            target = noise
        loss = F.mse_loss(pred.float(), target.float())
        opt.zero_grad(set_to_none=True)
        scaler.scale(loss).backward()
        scaler.unscale_(opt)
        if emb.grad is not None:  # only V*'s row learns (and only it counts for clipping)
            emb.grad[keep] = 0
        torch.nn.utils.clip_grad_norm_(kv_params + [emb], cfg.max_grad_norm)
        scaler.step(opt)
        scaler.update()
        with torch.no_grad():  # only V* may move: put every other row back, bit for bit
            emb[keep] = frozen_emb[keep]
        losses.append(float(loss.detach()))
        bar.set_postfix(loss=f"{np.mean(losses[-10:]):.4f}")
    bar.close()

    meta = _concept_meta(model_identity(sd_model), cfg, losses, prompt, device)
    save_concept(out_dir, unet, text_encoder, cfg.token, token_id, meta)
    unet.eval()
    text_encoder.eval()
    models = {"unet": unet, "text_encoder": text_encoder, "tokenizer": tokenizer, "vae": vae,
              "scheduler": comps["scheduler"]}
    return FinetuneResult(Path(out_dir), losses, time.perf_counter() - t0, token_id, models)
