"""Two CRR trainings side by side: each one's updates/s against one alone, one thread each.

The study runs two jobs at a time on a 2-core machine; this says whether they slow each
other down (thread oversubscription, memory bandwidth). A worker process times srl's CRR
update on the lift features dataset exactly as ``benchmarks/crr_updates.py`` builds it
(``srl-train``'s loss, Adam and soft targets, ``torch.set_num_threads(threads)`` as
``train.threads`` sets it). Blocks run alone, together, together, alone (ABBA) in
``--rounds`` rounds; the figure is the median over rounds of (mean rate of the two
together) / (rate alone). Target (issue 18): >= 0.9.

    python benchmarks/side_by_side.py [--seconds 10] [--rounds 2] [--batch 256] [--compile]

Writes ``benchmarks/results/side_by_side.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from common import write_result

HERE = Path(__file__).resolve()


def worker(args: argparse.Namespace) -> None:
    """One timed block in this process; prints its rate as JSON."""
    import torch
    from crr_updates import features_dataset, rate, srl_update

    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    path, _ = features_dataset()
    step = srl_update(path, "features", args.batch, compile=args.compile)
    for _ in range(3 if args.compile else 1):  # compile (and warm) outside the timed block
        step()
    print(json.dumps({"rate": rate(step, args.seconds), "threads": torch.get_num_threads()}))


def block(n: int, args: argparse.Namespace) -> list[float]:
    """``n`` workers started together; their rates."""
    cmd = [sys.executable, str(HERE), "--worker", "--seconds", str(args.seconds),
           "--batch", str(args.batch), "--threads", str(args.threads)]  # fmt: skip
    if args.compile:
        cmd.append("--compile")
    env = {**os.environ, "OMP_NUM_THREADS": str(args.threads)}
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, env=env) for _ in range(n)]
    rates = []
    for proc in procs:
        out, _ = proc.communicate(timeout=1800)
        if proc.returncode != 0:
            raise SystemExit(f"a worker failed (exit {proc.returncode})")
        rates.append(json.loads(out.strip().splitlines()[-1])["rate"])
    return rates


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0, help="per timed block")
    p.add_argument("--rounds", type=int, default=2, help="ABBA rounds")
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--threads", type=int, default=1, help="torch threads per worker")
    p.add_argument("--compile", action="store_true", help="torch.compile the loss")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--out", default="benchmarks/results/side_by_side.json")
    args = p.parse_args()
    if args.worker:
        worker(args)
        return
    load_before = os.getloadavg()[0]
    rounds = []
    for _ in range(args.rounds):
        alone_a, together_a, together_b, alone_b = (
            block(1, args),
            block(2, args),
            block(2, args),
            block(1, args),
        )
        alone = statistics.mean(alone_a + alone_b)
        together = statistics.mean(together_a + together_b)
        rounds.append({"alone": alone_a + alone_b, "together": together_a + together_b,
                       "ratio": together / alone})  # fmt: skip
        print(f"round {len(rounds)}: alone {alone:.1f} upd/s, each of two together "
              f"{together:.1f} upd/s, ratio {together / alone:.3f}", flush=True)  # fmt: skip
    ratio = statistics.median(r["ratio"] for r in rounds)
    print(
        f"two CRR trainings side by side (features, batch {args.batch}, {args.threads} "
        f"thread(s) each{', compiled' if args.compile else ''}): each keeps {ratio:.3f}x the "
        f"updates/s of one alone (median of {len(rounds)} ABBA rounds; target >= 0.9)"
    )
    write_result(
        {
            "benchmark": "side_by_side", "batch": args.batch, "threads": args.threads,
            "compile": args.compile, "seconds": args.seconds, "cpus": os.cpu_count(),
            "rounds": rounds, "ratio": ratio, "target": 0.9,
            "load_average_1min": {"before": load_before, "after": os.getloadavg()[0]},
        },
        args.out,
    )  # fmt: skip


if __name__ == "__main__":
    main()
