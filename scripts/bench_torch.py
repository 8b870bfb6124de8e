#!/usr/bin/env python3
"""PyTorch reference for `lingo bench train`: the LINGO denoiser's training step, timed.

`lingo bench train` times burn's training step on the CPU and runs this script in the same run,
with the same config, batch and thread count, so that it can report burn's speed as a ratio to
PyTorch's. The network is the one `model/README.md` specifies, layer for layer, sized by a
`model/configs/*.json`:

    tokens  [scene, text, hand goal, pelvis goal, frame 0 .. frame W-1]   (4 + W = 20 tokens)
    scene   ViT over the 8x8 patches of the C x 32 x 32 voxel image (C = 64 dual, 32 not), with
            a class token, a 17 x dim position embedding, `depth` pre-norm layers, a LayerNorm
            and Linear(dim, d) on the class token; or, with `scene.encoder = "flat"`,
            Linear(C*1024, dim) GELU Linear(dim, d) on the flattened grid. Masked to zero.
    text    text_out(text_in(e) + pe(frame) / sqrt(d/2)), text_in = Linear(384,d) GELU
            Linear(d,d), text_out = Linear(d,d); the pe term is dropped when
            `text.frame_embedding` is false (the layers, and so the parameters, stay).
    goals   hand: Linear(3,h) GELU Linear(h,d); pelvis: the same from 2 inputs, on (x, z) whose
            length is clamped to `motion.pelvis_goal_clamp`; both masked to zero when absent.
    frames  Linear(84, d) on the noised frames.
    + a learned 20 x d position embedding and the timestep embedding
      pe(t) Linear(d,d) GELU Linear(d,d), added to every token;
    then `layers` x nn.TransformerEncoderLayer(d, heads, ff, dropout, gelu, batch_first,
    norm_first), a LayerNorm and Linear(d, 84) on the frame tokens: the predicted noise.

    pe(p) = [sin(p w_i), cos(p w_i)], w_i = 10000^(-2i/d), i < d/2 (sines first).

One timed step is what a training step does after the data loader: draw t uniform in [0, T) and
the noise, noise the window (DDPM, betas linear from beta_start to beta_end; the history frames
are put back clean when `diffusion.clean_history`), forward in train mode (dropout active), the
Huber loss (delta `diffusion.huber_delta`, mean) on the noise of frames history..window, backward,
`clip_grad_norm_` to `train.grad_clip` (global L2 norm), AdamW (lr, weight_decay from `train`,
torch's default betas 0.9/0.999 and eps 1e-8). The batches themselves are random tensors of the
right shapes made before timing (a pool of 4, cycled): motion [B,16,84] uniform in [-1,1], voxels
[B,C,32,32] binary, text embeddings [B,384] of unit norm, frame index 0..60, hand goal [B,3],
pelvis goal [B,2], and Bernoulli(0.5) scene/hand/pelvis masks.

Usage:

    python3 scripts/bench_torch.py --config model/configs/paper.json --batch 32 --threads 2 \
        --warmup 2 --steps 5 [--device cpu|cuda]

prints ONE JSON line on stdout and nothing else (every log goes to stderr):

    {"group":"train","name":"torch_step","config":"paper","device":"cpu","batch":32,
     "threads":2,"steps_per_s":X,"windows_per_s":X,"ms_per_step":X,"params":N,
     "torch":"2.15.0+cu132"}

`ms_per_step` is the wall time of the `--steps` timed steps (after `--warmup` untimed ones)
divided by their number; `windows_per_s` = batch x steps_per_s. With `--device cuda` and CUDA
available, the model and the batches live on the GPU and the clock is read between
`torch.cuda.synchronize()` calls; without CUDA it falls back to the CPU (and says so on stderr
and in the "device" field). `torch.set_num_threads(--threads)` and
`torch.set_num_interop_threads(1)` are set before any work. Time on an otherwise idle machine:
with --threads at the core count, any other load stalls OpenMP's barriers (tiny, batch 32: 66 ms
a step on 1 thread but 885 ms on 2 while a cargo build held both cores).

The parameter count, `sum(p.numel() for p in model.parameters())` over the denoiser only (the
stage scheduler is trained apart and is not in the step; every parameter is trainable; the ViT
class token and both position embeddings count), goes to stderr as `params: N` with a
per-module breakdown; `--params-only` prints {"config":..,"params":N,"modules":{..}} on stdout
instead of timing, for the Rust side to check that it builds the same network.

Torch: when `import torch` fails (or with `--ensure-venv`), the script makes a virtual
environment at ~/.cache/lingo/torch-venv (or $LINGO_TORCH_VENV) with `python3 -m venv`, installs
a pinned torch there from PyPI and re-executes itself with that venv's python. PyPI's Linux torch
wheel is the CUDA build: libtorch_cuda.so, which libtorch.so needs even to run on the CPU, links
cudart, cuBLAS(Lt), cuFFT, cuSPARSE(Lt), cuFile, cuDNN, NCCL, NVRTC, nvshmem and CUPTI, so
`pip install torch --no-deps` alone does not import (libcudart.so.13 not found). The lightest
install that works is therefore torch with --no-deps plus its own dependency list less what is
only loaded on demand: triton (1.0 GB, torch.compile only), cuSOLVER (277 MB, GPU linalg only),
NVTX and cuda-bindings. That is TORCH_VERSION and TORCH_DEPS below (numpy among them, to keep
torch's import quiet): a download of about 2.4 GB in 25 wheels, 4.1 GB on disk (a plain
`pip install torch` is 5.4 GB), 80 s here with a warm pip cache, about 2 minutes cold. pip
reports triton and cuda-bindings as missing requirements; that is expected. No GPU or driver
is needed for `--device cpu`. Never used in CI. `--no-venv` turns the fallback off.
"""
import argparse
import json
import math
import os
import pathlib
import subprocess
import sys
import time

TORCH_VERSION = "2.15.0"
# torch 2.15.0's Requires-Dist, less triton, cuda-bindings and the cusolver/nvtx extras.
TORCH_DEPS = [
    "filelock",
    "typing-extensions>=4.13.0",
    "setuptools>=77.0.3",
    "sympy>=1.13.3",
    "networkx>=2.5.1",
    "jinja2",
    "fsspec>=0.8.5",
    "numpy",
    "cuda-toolkit[cublas,cudart,cufft,cufile,cupti,cusparse,nvjitlink,nvrtc]==13.2.2",
    "nvidia-cudnn-cu13==9.26.0.51",
    "nvidia-cusparselt-cu13==0.8.1",
    "nvidia-nccl-cu13==2.30.7",
    "nvidia-nvshmem-cu13==3.7.2",
]
REEXEC_ENV = "LINGO_BENCH_TORCH_REEXEC"


def log(*args):
    print("bench_torch:", *args, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------------
# The virtual environment


def venv_dir():
    return pathlib.Path(
        os.environ.get("LINGO_TORCH_VENV", "~/.cache/lingo/torch-venv")
    ).expanduser()


def ensure_venv():
    """Makes the venv with the pinned torch unless it is there; returns its python."""
    venv = venv_dir()
    python = venv / "bin" / "python"
    marker = venv / f".lingo-torch-{TORCH_VERSION}"
    if python.exists() and marker.exists():
        return python
    started = time.monotonic()
    if not python.exists():
        log(f"creating {venv}")
        venv.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(["python3", "-m", "venv", str(venv)], check=True, stdout=sys.stderr)
    pip = [str(python), "-m", "pip", "install", "--disable-pip-version-check", "-q"]
    log(f"installing torch=={TORCH_VERSION} (about 2.4 GB download, 4.1 GB on disk)")
    subprocess.run(pip + ["--no-deps", f"torch=={TORCH_VERSION}"], check=True, stdout=sys.stderr)
    subprocess.run(pip + TORCH_DEPS, check=True, stdout=sys.stderr)
    check = "import torch; x = torch.ones(2, requires_grad=True); (x * 2).sum().backward()"
    subprocess.run([str(python), "-c", check], check=True, stdout=sys.stderr)
    marker.write_text(TORCH_VERSION + "\n")
    log(f"torch venv ready in {time.monotonic() - started:.0f} s")
    return python


def in_venv():
    try:
        return pathlib.Path(sys.prefix).resolve() == venv_dir().resolve()
    except OSError:
        return False


def reexec(python):
    env = dict(os.environ, **{REEXEC_ENV: "1"})
    argv = [str(python), os.path.abspath(__file__)] + sys.argv[1:]
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(str(python), argv, env)


def import_torch(args):
    """Imports torch, making the venv and re-executing into it where needed."""
    if args.ensure_venv and not in_venv():
        if os.environ.get(REEXEC_ENV):
            sys.exit(f"bench_torch: re-executed but not running in {venv_dir()}")
        reexec(ensure_venv())
    try:
        import torch  # noqa: F401

        return torch
    except Exception as error:  # missing, or a broken install
        if args.no_venv or os.environ.get(REEXEC_ENV) or in_venv():
            sys.exit(f"bench_torch: cannot import torch: {error}")
        log(f"torch not importable here ({error}); using the venv")
        reexec(ensure_venv())


# ---------------------------------------------------------------------------------------------
# The model (built once torch is imported)


def build(torch, cfg):
    nn = torch.nn

    def sinusoid(p, d):
        """pe(p) = [sin(p w_i), cos(p w_i)], w_i = 10000^(-2i/d), i < d/2."""
        i = torch.arange(d // 2, device=p.device, dtype=torch.float32)
        w = torch.pow(10000.0, -2.0 * i / d)
        a = p.to(torch.float32)[..., None] * w
        return torch.cat([a.sin(), a.cos()], dim=-1)

    def encoder(d, heads, ff, dropout, layers):
        return nn.ModuleList(
            nn.TransformerEncoderLayer(
                d, heads, ff, dropout, activation="gelu", batch_first=True, norm_first=True
            )
            for _ in range(layers)
        )

    def mlp(i, h, o):
        return nn.Sequential(nn.Linear(i, h), nn.GELU(), nn.Linear(h, o))

    class SceneViT(nn.Module):
        def __init__(self, s, channels, d):
            super().__init__()
            self.patch = s["patch"]
            n = (s["grid"] // s["patch"]) ** 2
            self.patch_in = nn.Linear(channels * s["patch"] ** 2, s["dim"])
            self.cls = nn.Parameter(torch.randn(1, 1, s["dim"]) * 0.02)
            self.pos = nn.Parameter(torch.randn(1, n + 1, s["dim"]) * 0.02)
            self.layers = encoder(s["dim"], s["heads"], s["mlp"], s["dropout"], s["depth"])
            self.norm = nn.LayerNorm(s["dim"])
            self.out = nn.Linear(s["dim"], d)

        def forward(self, v):  # v [B, C, G, G]
            b, c, g, _ = v.shape
            p = self.patch
            # [B, C, G/p, p, G/p, p] -> [B, (G/p)^2 row-major, C*p*p channel-major]
            x = v.reshape(b, c, g // p, p, g // p, p).permute(0, 2, 4, 1, 3, 5)
            x = self.patch_in(x.reshape(b, (g // p) ** 2, c * p * p))
            x = torch.cat([self.cls.expand(b, -1, -1), x], dim=1) + self.pos
            for layer in self.layers:
                x = layer(x)
            return self.out(self.norm(x[:, 0]))

    class SceneFlat(nn.Module):
        def __init__(self, s, channels, d):
            super().__init__()
            self.net = mlp(channels * s["grid"] ** 2, s["dim"], d)

        def forward(self, v):
            return self.net(v.flatten(1))

    class Denoiser(nn.Module):
        def __init__(self, cfg):
            super().__init__()
            m, t, s, n = cfg["motion"], cfg["text"], cfg["scene"], cfg["denoiser"]
            d, h = n["d_model"], n["goal_hidden"]
            self.d = d
            self.features = 3 * m["joints"]
            self.window = m["window"]
            self.clamp = m["pelvis_goal_clamp"]
            self.frame_embedding = t["frame_embedding"]
            channels = s["grid"] * (2 if s["dual"] else 1)
            if s["encoder"] == "vit":
                self.scene = SceneViT(s, channels, d)
            elif s["encoder"] == "flat":
                self.scene = SceneFlat(s, channels, d)
            else:
                raise ValueError(f"scene.encoder {s['encoder']!r}: expected 'vit' or 'flat'")
            self.text_in = mlp(t["dim"], d, d)
            self.text_out = nn.Linear(d, d)
            self.hand = mlp(3, h, d)
            self.pelvis = mlp(2, h, d)
            self.time = mlp(d, d, d)
            self.frame_in = nn.Linear(self.features, d)
            self.pos = nn.Parameter(torch.randn(1, 4 + self.window, d) * 0.02)
            self.layers = encoder(d, n["heads"], n["ff"], n["dropout"], n["layers"])
            self.norm = nn.LayerNorm(d)
            self.frame_out = nn.Linear(d, self.features)

        def forward(self, x, t, voxels, text, frame, hand, pelvis, scene_mask, hand_mask,
                    pelvis_mask):
            d = self.d
            scene = self.scene(voxels) * scene_mask[:, None]
            e = self.text_in(text)
            if self.frame_embedding:
                e = e + sinusoid(frame, d) / math.sqrt(d / 2)
            text_tok = self.text_out(e)
            hand_tok = self.hand(hand) * hand_mask[:, None]
            xz = pelvis * torch.clamp(
                self.clamp / pelvis.norm(dim=-1, keepdim=True).clamp_min(1e-8), max=1.0
            )
            pelvis_tok = self.pelvis(xz) * pelvis_mask[:, None]
            tokens = torch.cat(
                [torch.stack([scene, text_tok, hand_tok, pelvis_tok], dim=1), self.frame_in(x)],
                dim=1,
            )
            tokens = tokens + self.pos + self.time(sinusoid(t, d))[:, None]
            for layer in self.layers:
                tokens = layer(tokens)
            return self.frame_out(self.norm(tokens[:, 4:]))

    return Denoiser(cfg)


def breakdown(model):
    def count(module):
        if isinstance(module, list):
            return sum(count(m) for m in module)
        return sum(p.numel() for p in module.parameters())

    modules = {
        "scene": count(model.scene),
        "text": count([model.text_in, model.text_out]),
        "goals": count([model.hand, model.pelvis]),
        "time": count(model.time),
        "frame_in": count(model.frame_in),
        "position": model.pos.numel(),
        "encoder": count(model.layers),
        "frame_out": count([model.norm, model.frame_out]),
    }
    total = count(model)
    assert sum(modules.values()) == total, (modules, total)
    return total, modules


# ---------------------------------------------------------------------------------------------


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", required=True, help="model/configs/*.json")
    ap.add_argument("--batch", type=int, default=None, help="default: the config's train.batch")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--params-only", action="store_true",
                    help="print the parameter counts as JSON on stdout and stop")
    ap.add_argument("--ensure-venv", action="store_true",
                    help=f"run in {venv_dir()} (made if needed) even where torch imports")
    ap.add_argument("--no-venv", action="store_true",
                    help="fail instead of making the venv when torch does not import")
    args = ap.parse_args()
    if args.steps < 1 or args.warmup < 0 or args.threads < 1:
        ap.error("--steps >= 1, --warmup >= 0, --threads >= 1")

    cfg = json.loads(pathlib.Path(args.config).read_text())
    torch = import_torch(args)
    torch.set_num_interop_threads(1)
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    F = torch.nn.functional

    model = build(torch, cfg)
    total, modules = breakdown(model)
    log(f"params: {total}")
    log("modules: " + json.dumps(modules))
    if args.params_only:
        print(json.dumps({"config": cfg["name"], "params": total, "modules": modules}))
        return

    device = args.device
    if device == "cuda" and not torch.cuda.is_available():
        log("--device cuda but CUDA is not available: timing on the CPU")
        device = "cpu"
    dev = torch.device(device)
    model = model.to(dev).train()

    m, s, diff, tr = cfg["motion"], cfg["scene"], cfg["diffusion"], cfg["train"]
    b, w, hist, feats = args.batch or tr["batch"], m["window"], m["history"], 3 * m["joints"]
    channels = s["grid"] * (2 if s["dual"] else 1)
    steps_t = diff["steps"]
    betas = torch.linspace(diff["beta_start"], diff["beta_end"], steps_t, dtype=torch.float64)
    abar = torch.cumprod(1.0 - betas, 0).to(torch.float32).to(dev)

    def batch():
        text = torch.randn(b, cfg["text"]["dim"])
        return {
            "x0": torch.rand(b, w, feats) * 2 - 1,
            "voxels": (torch.rand(b, channels, s["grid"], s["grid"]) < 0.2).float(),
            "text": text / text.norm(dim=-1, keepdim=True),
            "frame": torch.randint(0, 61, (b,)),
            "hand": torch.randn(b, 3) * 0.5,
            "pelvis": torch.randn(b, 2),
            "scene_mask": torch.bernoulli(torch.full((b,), 0.5)),
            "hand_mask": torch.bernoulli(torch.full((b,), 0.5)),
            "pelvis_mask": torch.bernoulli(torch.full((b,), 0.5)),
        }

    pool = [{k: v.to(dev) for k, v in batch().items()} for _ in range(4)]
    params = list(model.parameters())
    opt = torch.optim.AdamW(params, lr=tr["lr"], weight_decay=tr["weight_decay"])

    def step(data):
        x0 = data["x0"]
        t = torch.randint(0, steps_t, (b,), device=dev)
        eps = torch.randn_like(x0)
        a = abar[t][:, None, None]
        xt = a.sqrt() * x0 + (1 - a).sqrt() * eps
        if diff.get("clean_history", False):
            xt = torch.cat([x0[:, :hist], xt[:, hist:]], dim=1)
        pred = model(xt, t, data["voxels"], data["text"], data["frame"], data["hand"],
                     data["pelvis"], data["scene_mask"], data["hand_mask"], data["pelvis_mask"])
        loss = F.huber_loss(pred[:, hist:], eps[:, hist:], delta=diff["huber_delta"])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, tr["grad_clip"])
        opt.step()
        return loss

    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)
    log(f"config {cfg['name']}, device {device}, batch {b}, threads {args.threads}, "
        f"warmup {args.warmup}, steps {args.steps}, torch {torch.__version__}")
    for i in range(args.warmup):
        started = time.perf_counter()
        loss = step(pool[i % len(pool)])
        sync()
        log(f"warmup {i}: {1000 * (time.perf_counter() - started):.1f} ms, loss {loss.item():.4f}")
    sync()
    started = time.perf_counter()
    for i in range(args.steps):
        loss = step(pool[(args.warmup + i) % len(pool)])
    sync()
    elapsed = time.perf_counter() - started
    log(f"{args.steps} steps in {elapsed:.3f} s, last loss {loss.item():.4f}")

    print(json.dumps({
        "group": "train",
        "name": "torch_step",
        "config": cfg["name"],
        "device": device,
        "batch": b,
        "threads": args.threads,
        "steps_per_s": round(args.steps / elapsed, 4),
        "windows_per_s": round(b * args.steps / elapsed, 3),
        "ms_per_step": round(1000 * elapsed / args.steps, 3),
        "params": total,
        "torch": torch.__version__,
    }), flush=True)


if __name__ == "__main__":
    main()
