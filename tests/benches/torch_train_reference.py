"""PyTorch reference of volt's policy training step, for `scripts/bench-train.sh` (not CI).

The transformer-for-diffusion of ../shared/REFERENCE.md section 4 with volt's EAG future-action
tokens, in the same shapes as `volt bench inference --train-steps` (obs 8, action 8, To 2,
future actions 4, batch 64), float32, dropout on: a whole training step is the forward pass,
the MSE against the noise, the backward pass, AdamW (betas 0.9, 0.95, weight decay on weights
only), the cosine learning-rate schedule and the EMA of the weights. Batches are built before
timing. Prints the parameter count (it must equal volt's) and samples/s.

    python torch_train_reference.py --preset cpu|paper [--steps N] [--threads 2]
        [--obs-dim 8] [--action-dim 8] [--json]
"""

import argparse
import json
import math
import time

import torch
from torch import nn

PRESETS = {
    # layers, width, heads, feed-forward, horizon H, dropout (volt's Preset::cpu and ::paper)
    "cpu": dict(layers=2, width=128, heads=4, feedforward=512, horizon=16, dropout=0.1),
    "paper": dict(layers=8, width=256, heads=4, feedforward=1024, horizon=32, dropout=0.3),
}
OBS_HORIZON, FUTURE, BATCH = 2, 4, 64
DIFFUSION_STEPS = 100


def timestep_frequencies(width):
    half = width // 2
    return torch.exp(-torch.arange(half, dtype=torch.float32) * math.log(10000.0) / (half - 1))


class Denoiser(nn.Module):
    def __init__(self, p, obs_dim, action_dim):
        super().__init__()
        d, ff = p["width"], p["feedforward"]
        self.width = d
        self.obs_embedding = nn.Linear(obs_dim, d)
        self.future_embedding = nn.Linear(action_dim, d)
        self.future_null = nn.Parameter(torch.zeros(1, FUTURE, d))
        self.condition_position = nn.Parameter(torch.zeros(1, 1 + OBS_HORIZON + FUTURE, d))
        self.encoder = nn.Sequential(nn.Linear(d, ff), nn.Mish(), nn.Linear(ff, d))
        self.action_embedding = nn.Linear(action_dim, d)
        self.action_position = nn.Parameter(torch.zeros(1, p["horizon"], d))
        layer = nn.TransformerDecoderLayer(
            d, p["heads"], ff, p["dropout"], activation="gelu", batch_first=True, norm_first=True
        )
        self.decoder = nn.TransformerDecoder(layer, p["layers"])
        self.final_norm = nn.LayerNorm(d)
        self.head = nn.Linear(d, action_dim)
        self.register_buffer("frequencies", timestep_frequencies(d))
        h, tokens = p["horizon"], 1 + OBS_HORIZON + FUTURE
        causal = torch.triu(torch.full((h, h), float("-inf")), diagonal=1)
        memory = torch.zeros(h, tokens)
        for t in range(h):
            for s in range(1 + OBS_HORIZON):
                if t + 1 < s:
                    memory[t, s] = float("-inf")
        self.register_buffer("causal", causal)
        self.register_buffer("memory_mask", memory)
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.normal_(m.weight, 0.0, 0.02)
                nn.init.zeros_(m.bias)
        for e in (self.future_null, self.condition_position, self.action_position):
            nn.init.normal_(e, 0.0, 0.02)

    def forward(self, sample, timestep, obs, future, future_on):
        angles = timestep[:, None] * self.frequencies[None, :]
        time_token = torch.cat([angles.sin(), angles.cos()], 1)[:, None, :]
        on = future_on[:, None, None]
        future_tokens = self.future_embedding(future) * on + self.future_null * (1 - on)
        condition = torch.cat([time_token, self.obs_embedding(obs), future_tokens], 1) + self.condition_position
        memory = self.encoder(condition)
        x = self.action_embedding(sample) + self.action_position
        x = self.decoder(x, memory, tgt_mask=self.causal, memory_mask=self.memory_mask)
        return self.head(self.final_norm(x))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--preset", choices=sorted(PRESETS), default="cpu")
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--obs-dim", type=int, default=8)
    parser.add_argument("--action-dim", type=int, default=8)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    p = PRESETS[args.preset]
    model = Denoiser(p, args.obs_dim, args.action_dim)
    a = args.action_dim
    parameters = sum(t.numel() for t in model.parameters())
    decay = [t for n, t in model.named_parameters() if t.dim() >= 2 and "position" not in n and "null" not in n]
    no_decay = [t for n, t in model.named_parameters() if not (t.dim() >= 2 and "position" not in n and "null" not in n)]
    optimizer = torch.optim.AdamW(
        [{"params": decay, "weight_decay": 1e-6}, {"params": no_decay, "weight_decay": 0.0}],
        lr=1e-4,
        betas=(0.9, 0.95),
    )
    warmup, total = 200, max(args.steps, 1) + 1
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimizer,
        lambda s: s / warmup if s < warmup else 0.5 * (1 + math.cos(math.pi * (s - warmup) / max(1, total - warmup))),
    )
    ema = [t.detach().clone() for t in model.parameters()]
    h = p["horizon"]
    batches = [
        dict(
            sample=torch.randn(BATCH, h, a),
            noise=torch.randn(BATCH, h, a),
            timestep=torch.randint(0, DIFFUSION_STEPS, (BATCH,)).float(),
            obs=torch.rand(BATCH, OBS_HORIZON, args.obs_dim) * 2 - 1,
            future=torch.rand(BATCH, FUTURE, a) * 2 - 1,
            future_on=(torch.rand(BATCH) >= 0.3).float(),
        )
        for _ in range(8)
    ]
    model.train()
    elapsed = 0.0
    for step in range(args.steps + 1):
        b = batches[step % len(batches)]
        started = time.perf_counter()
        prediction = model(b["sample"], b["timestep"], b["obs"], b["future"], b["future_on"])
        loss = nn.functional.mse_loss(prediction, b["noise"])
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        schedule.step()
        s = max(0, step - 1)
        decay_rate = 0.0 if s <= 0 else min(max(1 - (1 + s) ** -0.75, 0.0), 0.9999)
        with torch.no_grad():
            for e, t in zip(ema, model.parameters()):
                e.mul_(decay_rate).add_(t.detach(), alpha=1 - decay_rate)
        # The first step is a warm-up, as on volt's side.
        if step > 0:
            elapsed += time.perf_counter() - started
    samples_per_s = args.steps * BATCH / max(elapsed, 1e-9)
    result = dict(
        side="pytorch",
        preset=args.preset,
        parameters=parameters,
        steps=args.steps,
        threads=args.threads,
        samples_per_s=samples_per_s,
        torch=torch.__version__,
    )
    if args.json:
        print(json.dumps(result))
    else:
        print(f"pytorch {torch.__version__} {args.preset}: {parameters} parameters, {samples_per_s:.0f} samples/s")


if __name__ == "__main__":
    main()
