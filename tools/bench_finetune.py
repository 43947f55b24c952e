"""Honest CPU cost of stage 1: one Custom Diffusion training step and one sampling step of the
full-size Stable Diffusion 1.5 UNet (public architecture, random weights: nothing is downloaded).

Each phase runs in its own subprocess so that its peak memory (ru_maxrss) is its own. Prints the
figures and the projected time of the default recipe (250 training steps; 8 samples x 50 steps
with classifier-free guidance, so each sampling step is a batch of 2).

    python tools/bench_finetune.py [--phase train|sample|vae] [--threads N] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

# SD-1.5's published unet/config.json (diffusers layout).
SD15_UNET = dict(
    sample_size=64, in_channels=4, out_channels=4, layers_per_block=2,
    block_out_channels=(320, 640, 1280, 1280), attention_head_dim=8, cross_attention_dim=768,
    down_block_types=("CrossAttnDownBlock2D", "CrossAttnDownBlock2D", "CrossAttnDownBlock2D", "DownBlock2D"),
    up_block_types=("UpBlock2D", "CrossAttnUpBlock2D", "CrossAttnUpBlock2D", "CrossAttnUpBlock2D"),
    norm_num_groups=32, act_fn="silu", center_input_sample=False, downsample_padding=1,
    flip_sin_to_cos=True, freq_shift=0, mid_block_scale_factor=1, norm_eps=1e-5,
)
SD15_VAE = dict(
    in_channels=3, out_channels=3, latent_channels=4, layers_per_block=2, sample_size=512,
    block_out_channels=(128, 256, 512, 512), norm_num_groups=32, act_fn="silu",
    down_block_types=("DownEncoderBlock2D",) * 4, up_block_types=("UpDecoderBlock2D",) * 4,
)
TRAIN_STEPS, SAMPLES, SAMPLE_STEPS = 250, 8, 50


def _peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def phase_train() -> dict:
    """One training step: grads only into attn2 K/V (Custom Diffusion), gradient checkpointing."""
    import torch
    from diffusers import UNet2DConditionModel

    from svgshade.concept.finetune import install_custom_diffusion

    torch.manual_seed(0)
    unet = UNet2DConditionModel(**SD15_UNET)
    unet.requires_grad_(False)
    params = install_custom_diffusion(unet)
    unet.enable_gradient_checkpointing()
    unet.train()
    opt = torch.optim.AdamW(params, lr=1e-5)
    x = torch.randn(1, 4, 64, 64)
    hidden = torch.randn(1, 77, 768, requires_grad=True)  # stands in for the V* embedding's grad path
    t0 = time.perf_counter()
    loss = torch.nn.functional.mse_loss(unet(x, torch.tensor([500]), hidden).sample, torch.randn_like(x))
    loss.backward()
    opt.step()
    dt = time.perf_counter() - t0
    n_trained = sum(p.numel() for p in params)
    n_base = sum(p.numel() for p in unet.parameters()) - n_trained  # without the processors' copies
    return {"train_step_s": dt, "train_peak_mib": _peak_mib(), "unet_params": n_base,
            "trained_params": n_trained}


def phase_sample() -> dict:
    """One denoising step with classifier-free guidance (a batch of 2) at 512² (64² latents)."""
    import torch
    from diffusers import UNet2DConditionModel

    torch.manual_seed(0)
    unet = UNet2DConditionModel(**SD15_UNET).eval()
    x = torch.randn(2, 4, 64, 64)
    hidden = torch.randn(2, 77, 768)
    with torch.no_grad():
        t0 = time.perf_counter()
        unet(x, torch.tensor([500]), hidden)
        dt = time.perf_counter() - t0
    return {"sample_step_s": dt, "sample_peak_mib": _peak_mib()}


def phase_vae() -> dict:
    """VAE encode (per training step) and decode (per sample) of one 512² image."""
    import torch
    from diffusers import AutoencoderKL

    torch.manual_seed(0)
    vae = AutoencoderKL(**SD15_VAE).eval()
    with torch.no_grad():
        t0 = time.perf_counter()
        z = vae.encode(torch.randn(1, 3, 512, 512)).latent_dist.mean
        t1 = time.perf_counter()
        vae.decode(z)
        t2 = time.perf_counter()
    return {"vae_encode_s": t1 - t0, "vae_decode_s": t2 - t1, "vae_peak_mib": _peak_mib()}


PHASES = {"train": phase_train, "sample": phase_sample, "vae": phase_vae}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--phase", choices=sorted(PHASES))
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args()
    if args.phase:
        import torch

        if args.threads:
            torch.set_num_threads(args.threads)
        print(json.dumps(PHASES[args.phase]()))
        return 0
    figures: dict = {"cpu_count": os.cpu_count(), "load_avg_before": os.getloadavg()}
    for ph in ("train", "sample", "vae"):
        cmd = [sys.executable, __file__, "--phase", ph, "--threads", str(args.threads)]
        out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        figures.update(json.loads(out.strip().splitlines()[-1]))
        print(f"{ph}: done", file=sys.stderr)
    figures["load_avg_after"] = os.getloadavg()
    train = TRAIN_STEPS * (figures["train_step_s"] + figures["vae_encode_s"])
    sample = SAMPLES * (SAMPLE_STEPS * figures["sample_step_s"] + figures["vae_decode_s"])
    figures.update(projected_finetune_s=train, projected_sampling_s=sample)
    print(f"UNet params {figures['unet_params'] / 1e6:.0f} M, trained (attn2 K/V) "
          f"{figures['trained_params'] / 1e6:.1f} M")
    print(f"train step (UNet fwd+bwd, grad ckpt, 64x64 latents): {figures['train_step_s']:.1f} s, "
          f"peak RSS {figures['train_peak_mib']:.0f} MiB")
    print(f"sampling step (UNet fwd, CFG batch 2):              {figures['sample_step_s']:.1f} s, "
          f"peak RSS {figures['sample_peak_mib']:.0f} MiB")
    print(f"VAE encode {figures['vae_encode_s']:.1f} s, decode {figures['vae_decode_s']:.1f} s (512x512), "
          f"peak RSS {figures['vae_peak_mib']:.0f} MiB")
    print(f"projected default recipe: finetune {TRAIN_STEPS} steps ~ {train / 3600:.1f} h; "
          f"{SAMPLES} samples x {SAMPLE_STEPS} steps ~ {sample / 3600:.1f} h")
    print(f"load average before/after: {figures['load_avg_before']} / {figures['load_avg_after']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
