"""Finding and loading Stable Diffusion 1.5 weights, strictly offline.

Weights come from a local diffusers directory the user names, or from the Hugging Face cache in
offline mode. Nothing here ever touches the network; a missing model is one clear
:class:`ModelNotFoundError` saying what is needed and where to put it.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

from ..errors import ModelNotFoundError

# Set before huggingface_hub is imported anywhere below, so that it never tries the network.
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("HF_HUB_DISABLE_TELEMETRY", "1")

SD_REPO_IDS = ("runwayml/stable-diffusion-v1-5", "stable-diffusion-v1-5/stable-diffusion-v1-5")
SD_SUBFOLDERS = ("unet", "vae", "text_encoder", "tokenizer", "scheduler")

_HOWTO = (
    "svgshade needs Stable Diffusion 1.5 in the diffusers layout of runwayml/stable-diffusion-v1-5 "
    "(model_index.json plus unet/, vae/, text_encoder/, tokenizer/, scheduler/). On a machine with "
    "internet run `huggingface-cli download stable-diffusion-v1-5/stable-diffusion-v1-5 --local-dir "
    "DIR` (or put it in the Hugging Face cache) and pass --sd-model DIR"
)


def _missing_parts(folder: Path) -> list[str]:
    missing = [] if (folder / "model_index.json").is_file() else ["model_index.json"]
    missing += [f"{s}/" for s in SD_SUBFOLDERS if not (folder / s).is_dir()]
    return missing


def resolve_sd_model(sd_model: str | os.PathLike | None) -> Path:
    """A local directory holding an SD-1.5-layout diffusers model.

    ``sd_model`` is a directory, a Hugging Face repo id looked up in the local cache only, or None
    (the cache copy of runwayml/stable-diffusion-v1-5 or its mirror).
    """
    if sd_model is not None and Path(sd_model).expanduser().exists():
        folder = Path(sd_model).expanduser().resolve()
        missing = _missing_parts(folder) if folder.is_dir() else ["(it is not a directory)"]
        if missing:
            raise ModelNotFoundError(f"{folder} is not a diffusers model: missing {', '.join(missing)}. "
                                     + _HOWTO)
        return folder
    repo_ids = SD_REPO_IDS if sd_model is None else (str(sd_model),)
    text = str(sd_model) if sd_model is not None else ""
    if sd_model is not None and (text.count("/") != 1 or text[0] in "/.~" or text.endswith("/")):
        raise ModelNotFoundError(f"model directory {sd_model} does not exist. " + _HOWTO)
    try:
        from huggingface_hub import snapshot_download
    except ImportError:  # pragma: no cover - huggingface_hub comes with diffusers
        snapshot_download = None
    if snapshot_download is not None:
        for repo in repo_ids:
            try:
                path = Path(snapshot_download(repo, local_files_only=True))
            except Exception:  # noqa: BLE001 - any failure means "not in the cache"
                continue
            if not _missing_parts(path):
                return path
    where = "the Hugging Face cache" if sd_model is None else f"{sd_model!r} (not a directory, not cached)"
    raise ModelNotFoundError(f"Stable Diffusion 1.5 weights not found in {where}. " + _HOWTO)


def model_identity(sd_model: str | os.PathLike | None) -> dict[str, Any]:
    """A cheap fingerprint of the weights (path, sizes, mtimes) for the pipeline's rerun checks."""
    folder = resolve_sd_model(sd_model)
    h = hashlib.sha256()
    for sub in sorted(SD_SUBFOLDERS) + [""]:
        d = folder / sub
        for f in sorted(d.iterdir()) if d.is_dir() else []:
            if f.is_file():
                st = f.stat()
                h.update(f"{sub}/{f.name}:{st.st_size}:{int(st.st_mtime)}".encode())
    return {"path": str(folder), "fingerprint": h.hexdigest()[:16]}


def _quiet() -> None:
    """Keep library chatter (accelerate hints, dtype notes) off the user's terminal; errors stay."""
    try:
        import diffusers.utils.logging as dlog
        import transformers.utils.logging as tlog

        dlog.set_verbosity_error()
        tlog.set_verbosity_error()
    except ImportError:  # pragma: no cover
        pass


def _guard(what: str, folder: Path, fn: Any) -> Any:
    try:
        return fn()
    except (OSError, ValueError) as exc:
        raise ModelNotFoundError(f"cannot load {what} from {folder}: {str(exc).splitlines()[0]}. "
                                 + _HOWTO) from exc


def load_sd_components(sd_model: str | os.PathLike | None) -> dict[str, Any]:
    """The five SD parts as separate fp32 modules (for training, where each gets its own dtype)."""
    from diffusers import AutoencoderKL, UNet2DConditionModel
    from diffusers.schedulers import KarrasDiffusionSchedulers  # noqa: F401 - forces scheduler import
    from transformers import CLIPTextModel, CLIPTokenizer

    folder = resolve_sd_model(sd_model)
    _quiet()
    kw = {"local_files_only": True}
    sched = _guard("the scheduler", folder, lambda: _load_scheduler(folder))
    return {
        "tokenizer": _guard("the tokenizer", folder,
                            lambda: CLIPTokenizer.from_pretrained(folder, subfolder="tokenizer", **kw)),
        "text_encoder": _guard("the text encoder", folder,
                               lambda: CLIPTextModel.from_pretrained(folder, subfolder="text_encoder", **kw)),
        "unet": _guard("the UNet", folder,
                       lambda: UNet2DConditionModel.from_pretrained(folder, subfolder="unet", **kw)),
        "vae": _guard("the VAE", folder,
                      lambda: AutoencoderKL.from_pretrained(folder, subfolder="vae", **kw)),
        "scheduler": sched,
    }


def _load_scheduler(folder: Path) -> Any:
    from diffusers import DDPMScheduler

    return DDPMScheduler.from_pretrained(folder, subfolder="scheduler", local_files_only=True)


def load_sd_pipeline(sd_model: str | os.PathLike | None, *, device: str = "cpu",
                     dtype: Any = None) -> Any:
    """A StableDiffusionPipeline from local files only, without the safety checker."""
    import torch
    from diffusers import StableDiffusionPipeline

    folder = resolve_sd_model(sd_model)
    _quiet()
    pipe = _guard("the Stable Diffusion pipeline", folder, lambda: StableDiffusionPipeline.from_pretrained(
        folder, local_files_only=True, safety_checker=None, feature_extractor=None,
        requires_safety_checker=False, dtype=dtype or torch.float32))
    return pipe.to(device)
