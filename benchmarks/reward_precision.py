"""The pixel reward net in bfloat16 against float32: training steps/s and scoring rows/s.

The default pixel head (``RewardHead("pixels")``: 32-channel conv trunk, 256-256 MLP) as
``scale.reward_pixel_precision`` runs it: ``fp32``, and ``bf16`` autocast over the convs
(weights, Adam and the loss in float32). In one run and in alternating blocks (so load
drifts hit both alike), on one thread: Adam steps on a batch of ``--batch`` rows (the
``cpu`` scale's 64 rows from each of TGR's three pools: 192), with DrQ shifts, and no-grad
scoring in 128-row chunks (a pixel head's ``chunk_rows()`` on a CPU: the relabelling's and
V's path). The baseline is fp32 in the same run. On a CPU without native bfloat16 (no AMX,
no AVX512-BF16) bf16 is emulated and slower: ``auto`` then takes fp32, which the JSON says.
Writes ``benchmarks/results/reward_precision.json``.

    python benchmarks/reward_precision.py [--steps 10] [--blocks 3] [--batch 192]
"""

from __future__ import annotations

import argparse
import os
import time

import torch
import torch.nn.functional as F
from common import write_result

from srl.data.portable import arithmetic
from srl.nets.precision import native_bf16, resolve_precision
from srl.rewards.nets import RewardHead

PRECISIONS = ("fp32", "bf16")
CHUNK = 128


def make(precision: str, batch: int) -> tuple:
    torch.manual_seed(0)
    head = RewardHead("pixels", precision=precision)
    optim = torch.optim.Adam(head.parameters(), lr=3e-4)
    g = torch.Generator().manual_seed(1)
    images = [torch.randint(0, 256, (batch, 64, 64, 3), dtype=torch.uint8, generator=g)]
    images.append(torch.randint(0, 256, (batch, 64, 64, 3), dtype=torch.uint8, generator=g))
    proprio, labels = torch.randn(batch, 36, generator=g), torch.rand(batch, 1, generator=g)
    return head, optim, (*images, proprio), labels


def train_block(head, optim, inputs, labels, steps: int) -> float:
    head.train()
    start = time.perf_counter()
    for _ in range(steps):
        loss = F.binary_cross_entropy_with_logits(head(*inputs), labels)
        optim.zero_grad(set_to_none=True)
        loss.backward()
        optim.step()
    return (time.perf_counter() - start) / steps


@torch.no_grad()
def score_block(head, inputs, chunks: int) -> float:
    head.eval()
    rows = [x[:CHUNK] for x in inputs]
    start = time.perf_counter()
    for _ in range(chunks):
        torch.sigmoid(head(*rows))
    return chunks * CHUNK / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=10, help="Adam steps per block")
    parser.add_argument("--chunks", type=int, default=10, help="scoring chunks per block")
    parser.add_argument("--blocks", type=int, default=3)
    parser.add_argument("--batch", type=int, default=192)
    parser.add_argument("--out", default="benchmarks/results/reward_precision.json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    nets = {p: make(p, args.batch) for p in PRECISIONS}
    for head, optim, inputs, labels in nets.values():  # warm-up: oneDNN picks its kernels
        train_block(head, optim, inputs, labels, 2)
        score_block(head, inputs, 2)
    step_s = {p: [] for p in PRECISIONS}
    rows_s = {p: [] for p in PRECISIONS}
    for _ in range(args.blocks):
        for p, (head, optim, inputs, labels) in nets.items():
            step_s[p].append(train_block(head, optim, inputs, labels, args.steps))
            rows_s[p].append(score_block(head, inputs, args.chunks))
    best_step = {p: min(v) for p, v in step_s.items()}
    best_rows = {p: max(v) for p, v in rows_s.items()}
    result = {
        "benchmark": "reward_precision",
        "machine": {k: v for k, v in arithmetic(False).items() if k != "pinned"},
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "native_bf16": native_bf16("cpu"),
        "auto_resolves_to": resolve_precision("auto", "cpu"),
        "threads": 1,
        "batch": args.batch,
        "chunk_rows": CHUNK,
        "train_steps_per_s": {p: 1.0 / s for p, s in best_step.items()},
        "score_rows_per_s": best_rows,
        "baseline": "fp32, same run, same net and inputs",
        "train_speedup_bf16": best_step["fp32"] / best_step["bf16"],
        "score_speedup_bf16": best_rows["bf16"] / best_rows["fp32"],
        "blocks": {"train_s_per_step": step_s, "score_rows_per_s": rows_s},
        "load_average_1min": os.getloadavg()[0],
    }
    for p in PRECISIONS:
        print(
            f"{p}: {result['train_steps_per_s'][p]:.2f} steps/s (batch {args.batch}), "
            f"{best_rows[p]:.0f} rows/s scored"
        )
    print(
        f"bf16 / fp32 (the baseline, same run): training {result['train_speedup_bf16']:.2f}x, "
        f"scoring {result['score_speedup_bf16']:.2f}x; auto here: {result['auto_resolves_to']}"
    )
    write_result(result, args.out)


if __name__ == "__main__":
    main()
