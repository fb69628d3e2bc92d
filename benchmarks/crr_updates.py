"""CRR training updates/s end to end, srl against d3rlpy's CRR in the same run; GFLOP/s.

One update = sample a batch from the dataset, CRR actor + critic losses, backward, Adam
step, target update. srl: ``TrajectoryDataset.sample()`` -> ``CRRLoss`` -> Adam ->
``SoftUpdate``. d3rlpy 2.8: ``MDPDataset.sample_transition_batch`` -> ``CRR.update``
(its own sampling). Same MLP widths (256-256; critic with LayerNorm), 4 action samples,
mean advantage, exp weights, soft targets. Features: the real lift dataset (its own feature and proprio sizes, read from the manifest).
Pixels: a synthetic two-camera 64x64 dataset; srl runs its shared ``PixelEncoder`` once
on s and once on s' per update, d3rlpy a separate conv encoder in actor, critic and both
targets (its observation: both cameras stacked as 6 channels, no proprio; conv widths as
ours, feature size 256). FLOPs per update are counted with ``torch.utils.flop_counter``
for each library, and GFLOP/s is reported against a ``torch.mm`` peak measured here.
Blocks alternate srl, d3rlpy, d3rlpy, srl (ABBA) so that load drifts cancel, in ``--rounds``
rounds; a speedup is the median of the rounds' ratios, each listed in the JSON. With features,
srl is also measured with its loss under ``torch.compile`` (srl-train's ``train.compile=true``),
in the same ABBA pattern around d3rlpy; its compile time (the first update) is reported apart
and left out of the rate. ``--no-compile`` skips it. With pixels, srl is also measured with
its conv trunk in bfloat16 autocast (``agent.model.pixel_precision=bf16``), against d3rlpy's whole
update under the same autocast (d3rlpy has no precision option; the wrapper is ours) and
against d3rlpy in fp32, with GFLOP/s against a bf16 ``torch.mm`` peak.

    python benchmarks/crr_updates.py [--seconds 8] [--rounds 3] [--threads 1] [--no-compile] [--obs pixels]

Without a lift features dataset (a fresh clone), it first generates a small one
(``GENERATED_EPISODES`` episodes, ground-truth rewards) into ``data/``, says so, and
records it in the JSON; later runs reuse it.

CPU only on this machine (no GPU). Writes ``benchmarks/results/crr_updates.json``.
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch
from common import write_result
from tensordict import TensorDict
from torch.utils.flop_counter import FlopCounterMode
from torchrl.objectives import SoftUpdate

from srl.data import ShardWriter, TrajectoryDataset, to_d3rlpy
from srl.nets import make_actor, make_critic, make_encoder
from srl.objectives import CRRConfig, CRRLoss
from srl.optim import adam

FEATURES = Path("runs/relabelled/lift36-gt")  # studies/relabel_gt.py of the fallback
FEATURES_FALLBACK = Path("data/lift-features-cpu-seed0")
GENERATED = Path("data/lift-features-bench60-seed0")  # made here when neither exists
GENERATED_EPISODES = 60
HIDDEN = (256, 256)


def pixel_dataset(dest: Path, episodes: int = 8, length: int = 100) -> Path:
    rng = torch.Generator().manual_seed(0)
    writer = ShardWriter(dest, shard_steps=400)
    for index in range(episodes):
        pix = lambda: torch.randint(0, 256, (length, 64, 64, 3), dtype=torch.uint8, generator=rng)
        done = torch.zeros(length, 1, dtype=torch.bool)
        done[-1] = True
        rows = TensorDict(
            {
                "pixels_front": pix(), "pixels_hand": pix(),
                "proprio": torch.randn(length, 36, generator=rng),
                "action": torch.rand(length, 9, generator=rng) * 2 - 1,
                "expert_action": torch.zeros(length, 9), "step_count": torch.arange(length),
                "gt_success": torch.zeros(length, 1, dtype=torch.bool),
                "next": {"done": done, "terminated": torch.zeros_like(done), "truncated": done.clone(),
                         "reward": torch.rand(length, 1, generator=rng)},
            },
            batch_size=[length],
        )  # fmt: skip
        final = TensorDict(
            {"pixels_front": pix()[:1], "pixels_hand": pix()[:1], "proprio": torch.randn(1, 36)},
            [1],
        )
        info = TensorDict(
            {"length": torch.tensor([length]), "gt_solved": torch.zeros(1, dtype=torch.bool)}, [1]
        )
        writer.add(index, {"steps": rows, "final": final, "episodes": info})
    writer.finalise(task="lift", obs="pixels", generator={"benchmark": True})
    return dest


def srl_update(path: Path, obs: str, batch: int, compile: bool = False, precision: str = "fp32"):
    ds = TrajectoryDataset(path, batch_size=batch, check_values=False)
    if obs == "features":
        shapes = ds.manifest.keys["steps"]
        encoder = make_encoder(
            "features", features_dim=shapes["features"].shape[-1],
            proprio_dim=shapes["proprio"].shape[-1], embed_dim=None,
        )  # fmt: skip
    else:
        encoder = make_encoder("pixels", precision=precision)
    dim = encoder.module.out_dim
    actor = make_actor(dim, -torch.ones(9), torch.ones(9), hidden_dims=HIDDEN)
    critic = make_critic(dim, 9, hidden_dims=HIDDEN)
    loss = CRRLoss(actor, critic, encoder_network=encoder, config=CRRConfig())
    loss.make_value_estimator(gamma=0.99)
    updater = SoftUpdate(loss, tau=0.005)
    optim = adam(loss.parameters(), lr=3e-4)  # srl-train's optimiser
    forward = torch.compile(loss) if compile else loss  # as srl-train's train.compile=true

    def step() -> None:
        out = forward(ds.sample())
        optim.zero_grad()
        (out["loss_actor"] + out["loss_qvalue"]).backward()
        optim.step()
        updater.step()

    return step


def d3rlpy_update(path: Path, obs: str, batch: int):
    import d3rlpy

    ds = TrajectoryDataset(path, check_values=False)
    rows = ds.storage[:]
    if obs == "features":
        x = torch.cat([rows["features"], rows["proprio"]], -1).numpy()
        encoder = d3rlpy.models.VectorEncoderFactory(hidden_units=list(HIDDEN))
        critic_encoder = d3rlpy.models.VectorEncoderFactory(
            hidden_units=list(HIDDEN), use_layer_norm=True
        )
    else:
        x = torch.cat([rows["pixels_front"], rows["pixels_hand"]], -1).permute(0, 3, 1, 2).numpy()
        filters = [[32, 3, 2], [32, 3, 1], [32, 3, 1], [32, 3, 1]]
        encoder = d3rlpy.models.PixelEncoderFactory(filters=filters, feature_size=256)
        critic_encoder = encoder
    dataset = to_d3rlpy(rows, x)
    crr = d3rlpy.algos.CRRConfig(
        batch_size=batch, actor_encoder_factory=encoder, critic_encoder_factory=critic_encoder,
        weight_type="exp", advantage_type="mean", n_action_samples=4,
        target_update_type="soft", tau=0.005,
    ).create(device=False)  # fmt: skip
    crr.build_with_dataset(dataset)

    def step() -> None:
        crr.update(dataset.sample_transition_batch(batch))

    return step


class _GlobalOnly:
    """Stands in for ``FlopCounterMode``'s module tracker, which cannot walk
    TensorDict-parameterised modules; every FLOP is then counted once, under "Global"."""

    parents = ("Global",)

    def __enter__(self):
        return self

    def __exit__(self, *args):
        return None


def flops_of(step) -> float:
    """FLOPs of one update (matmuls and convs, forward and backward), counted at dispatch.

    (The profiler's ``with_flops`` would count a vmapped linear three times: addmm, mm, bmm.)
    """
    step()
    counter = FlopCounterMode(display=False)
    counter.mod_tracker = _GlobalOnly()
    with counter:
        step()
    return float(counter.get_total_flops())


def rate(step, seconds: float, min_iters: int = 3) -> float:
    step()  # warm-up
    n, start = 0, time.perf_counter()
    while n < min_iters or time.perf_counter() - start < seconds:
        step()
        n += 1
    return n / (time.perf_counter() - start)


def ratios(rounds: list[dict], num: str, den: str) -> list[float] | None:
    """Each round's ``num`` rate over its ``den`` rate (``None`` if either was not timed)."""
    if num not in rounds[0] or den not in rounds[0]:
        return None
    return [r[num] / r[den] for r in rounds]


def median(values: list[float] | None) -> float | None:
    return float(np.median(values)) if values else None


def autocast_bf16(step):
    """``step`` under ``torch.autocast("cpu", bfloat16)`` (d3rlpy's whole update)."""

    def wrapped() -> None:
        with torch.autocast("cpu", dtype=torch.bfloat16):
            step()

    return wrapped


def mm_peak(seconds: float = 2.0, n: int = 1024, dtype: torch.dtype = torch.float32) -> float:
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    return rate(lambda: torch.mm(a, b), seconds) * 2 * n**3 / 1e9


def features_dataset() -> tuple[Path, bool]:
    """The lift features dataset to time on, and whether this run generated it."""
    from srl.rewards.relabel import ground_truth_relabelled

    for path in (FEATURES, FEATURES_FALLBACK):
        if (path / "manifest.json").exists():
            return path, False
    relabelled = GENERATED.parent / "relabelled" / f"{GENERATED.name}-gt"
    if (relabelled / "manifest.json").exists():
        return relabelled, False
    print(
        f"no lift features dataset ({FEATURES} or {FEATURES_FALLBACK}): generating "
        f"{GENERATED_EPISODES} episodes into {GENERATED} (reused next time)",
        flush=True,
    )
    from srl import jobs

    jobs.generate_dataset(
        "lift", obs="features", scale="tiny", root=GENERATED.parent,
        overrides=[f"scale.episodes={GENERATED_EPISODES}", f"data.name={GENERATED.name}"],
    )  # fmt: skip
    return ground_truth_relabelled(GENERATED, relabelled).root, True


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=8.0, help="per timed block")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--rounds", type=int, default=3, help="ABBA rounds per case (median speedup)")
    p.add_argument("--no-compile", action="store_true", help="skip the torch.compile'd srl rows")
    p.add_argument("--obs", choices=("features", "pixels"), action="append",
                   help="only these cases (repeatable; default: both)")  # fmt: skip
    p.add_argument("--out", default="benchmarks/results/crr_updates.json")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    logging.getLogger("d3rlpy").setLevel(logging.ERROR)
    warnings.filterwarnings("ignore")
    try:
        import d3rlpy  # noqa: F401

        have_d3rlpy = True
    except ImportError:
        have_d3rlpy = False
    tmp = Path(tempfile.mkdtemp(prefix="crr_bench_"))
    pixels = pixel_dataset(tmp / "pixels")
    cases = [("features", 256), ("features", 1024), ("pixels", 64), ("pixels", 256)]
    cases = [case for case in cases if args.obs is None or case[0] in args.obs]
    features, generated = (None, False)
    if any(obs == "features" for obs, _ in cases):
        features, generated = features_dataset()
    load_before = os.getloadavg()[0]
    peak_before, bf16_peak_before = mm_peak(), mm_peak(dtype=torch.bfloat16)
    results = []
    for obs, batch in cases:
        path = features if obs == "features" else pixels
        srl = srl_update(path, obs, batch)
        d3 = d3rlpy_update(path, obs, batch) if have_d3rlpy else None
        srl_flops, d3_flops = flops_of(srl), flops_of(d3) if d3 else None
        seconds = args.seconds / (2 if obs == "pixels" and batch == 256 else 1)
        compiled, compile_s, bf16 = None, None, None
        if obs == "features" and not args.no_compile:
            compiled = srl_update(path, obs, batch, compile=True)
            start = time.perf_counter()
            compiled()  # compiles the loss's forward and backward
            compile_s = time.perf_counter() - start
        if obs == "pixels":
            bf16 = srl_update(path, obs, batch, precision="bf16")
        steps = {"srl": srl, "srl_compiled": compiled, "srl_bf16": bf16, "d3rlpy": d3,
                 "d3rlpy_bf16": autocast_bf16(d3) if d3 and bf16 else None}  # fmt: skip
        steps = {name: step for name, step in steps.items() if step is not None}
        rounds = []
        for _ in range(args.rounds):  # each round ABBA over every variant: a, b, .., b, a
            order = [*steps, *reversed(steps)]
            r = {name: [] for name in steps}
            for name in order:
                r[name].append(rate(steps[name], seconds / 2))
            rounds.append({name: float(np.mean(v)) for name, v in r.items()})
        ups = {name: float(np.mean([r[name] for r in rounds])) for name in steps}
        eager, comp = ratios(rounds, "srl", "d3rlpy"), ratios(rounds, "srl_compiled", "d3rlpy")
        half = ratios(rounds, "srl_bf16", "d3rlpy_bf16")
        half_fp32 = ratios(rounds, "srl_bf16", "d3rlpy")
        srl_ups, d3_ups = ups["srl"], ups.get("d3rlpy")
        row = {
            "obs": obs, "batch": batch, "srl_updates_per_s": srl_ups,
            "srl_gflop_per_update": srl_flops / 1e9, "srl_gflop_per_s": srl_ups * srl_flops / 1e9,
            "d3rlpy_updates_per_s": d3_ups,
            "d3rlpy_gflop_per_update": d3_flops / 1e9 if d3 else None,
            "d3rlpy_gflop_per_s": d3_ups * d3_flops / 1e9 if d3 else None,
            # speedups: the median of the rounds' ratios (each round's rates share its load)
            "speedup": median(eager), "speedup_rounds": eager,
            "srl_compiled_updates_per_s": ups.get("srl_compiled"), "srl_compile_s": compile_s,
            "speedup_compiled": median(comp), "speedup_compiled_rounds": comp,
            "srl_bf16_updates_per_s": ups.get("srl_bf16"),
            "srl_bf16_gflop_per_s": ups["srl_bf16"] * srl_flops / 1e9 if bf16 else None,
            "d3rlpy_bf16_updates_per_s": ups.get("d3rlpy_bf16"),
            # bf16 against bf16 (d3rlpy's whole update under the same autocast), and against
            # d3rlpy's default fp32
            "speedup_bf16": median(half), "speedup_bf16_rounds": half,
            "speedup_bf16_vs_fp32_d3rlpy": median(half_fp32),
        }  # fmt: skip
        results.append(row)
        print(f"{obs:8s} batch {batch:5d}: " + ", ".join(
            f"{name} {value:.2f} upd/s" for name, value in ups.items()
        ) + "".join(
            f"; {key} {row[key]:.2f}x" for key in
            ("speedup", "speedup_compiled", "speedup_bf16", "speedup_bf16_vs_fp32_d3rlpy")
            if row[key] is not None
        ) + (f" (compile {compile_s:.0f} s)" if compile_s else ""), flush=True)  # fmt: skip
    peak = (peak_before + mm_peak()) / 2
    bf16_peak = (bf16_peak_before + mm_peak(dtype=torch.bfloat16)) / 2
    for row in results:
        row["srl_fraction_of_mm_peak"] = row["srl_gflop_per_s"] / peak
        if row["srl_bf16_gflop_per_s"] is not None:
            row["srl_bf16_fraction_of_bf16_mm_peak"] = row["srl_bf16_gflop_per_s"] / bf16_peak
        if row["d3rlpy_gflop_per_s"] is not None:
            row["d3rlpy_fraction_of_mm_peak"] = row["d3rlpy_gflop_per_s"] / peak
    print(
        f"torch.mm peak (1024x1024, {args.threads} thread(s)): fp32 {peak:.1f} GFLOP/s, "
        f"bf16 {bf16_peak:.1f} GFLOP/s"
    )
    write_result(
        {
            "benchmark": "crr_updates", "device": "cpu", "threads": args.threads,
            "mm_peak_gflop_per_s": peak, "bf16_mm_peak_gflop_per_s": bf16_peak, "cases": results,
            "load_average_1min": [load_before, os.getloadavg()[0]],  # at start and end
            "features_dataset": str(features) if features else None,
            "features_dataset_generated": (
                f"{GENERATED_EPISODES} lift episodes generated by this run" if generated else None
            ),
            "note": "CPU only (no GPU on this machine); the 2 cores are shared with other jobs",
        },
        args.out,
    )  # fmt: skip


if __name__ == "__main__":
    main()
