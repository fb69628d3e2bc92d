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

The ``study`` case is the study's own update (``agent=crr_mc scale=cpu``) against d3rlpy;
``study_history`` the same update with ``obs.policy_frames=4`` (each row's three earlier
steps read back from the storage by ``FrameHistory``) against it with one frame, in the
same ABBA rounds, with each one's sampling share of the update.

    python benchmarks/crr_updates.py [--seconds 8] [--rounds 3] [--threads 1] [--no-compile] [--obs pixels]
    python benchmarks/crr_updates.py --device cuda --obs pixels --batch 256   # on a GPU machine

``--device cuda`` runs both libraries' updates on the GPU (batches sampled on the CPU and
moved, as srl-train does; every timed block ends with a synchronise), the peaks with
4096x4096 products there, and names the GPU in the JSON.

Without a lift features dataset (a fresh clone), it first generates a small one
(``GENERATED_EPISODES`` episodes, ground-truth rewards) into ``data/``, says so, and
records it in the JSON; later runs reuse it.

Writes ``benchmarks/results/crr_updates.json``.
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
from srl.nets import PixelEncoder, make_actor, make_critic, make_encoder
from srl.nets.precision import autocast
from srl.objectives import CRRConfig, CRRLoss
from srl.optim import adam
from srl.trainers import UpdateStep

FEATURES = Path("runs/relabelled/lift36-gt")  # studies/relabel_gt.py of the fallback
FEATURES_FALLBACK = Path("data/lift-features-cpu-seed0")
GENERATED = Path("data/lift-features-bench60-seed0")  # made here when neither exists
GENERATED_EPISODES = 60
HIDDEN = (256, 256)
HISTORY_FRAMES = 4  # the study_history case's obs.policy_frames (the capacity study's)
DEVICE = torch.device("cpu")  # --device


def sync() -> None:
    """Waits for the device's queued work (a no-op on the CPU)."""
    if DEVICE.type == "cuda":
        torch.cuda.synchronize(DEVICE)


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
    """srl's update as srl-train runs it: ``UpdateStep`` (losses, backward, NaN check, Adam,
    target update; ``compile`` the losses-and-gradients region) with every net in
    ``precision``, on a fresh ``TrajectoryDataset.sample()`` each call."""
    ds = TrajectoryDataset(path, batch_size=batch, check_values=False)
    if obs == "features":
        shapes = ds.manifest.keys["steps"]
        encoder = make_encoder(
            "features", features_dim=shapes["features"].shape[-1],
            proprio_dim=shapes["proprio"].shape[-1], embed_dim=None, precision=precision,
        )  # fmt: skip
    else:
        encoder = make_encoder("pixels", precision=precision)
    dim = encoder.module.out_dim
    actor = make_actor(dim, -torch.ones(9), torch.ones(9), hidden_dims=HIDDEN, precision=precision)
    critic = make_critic(dim, 9, hidden_dims=HIDDEN, precision=precision)
    loss = CRRLoss(actor, critic, encoder_network=encoder, config=CRRConfig())
    loss.make_value_estimator(gamma=0.99)
    loss.to(DEVICE)
    ds.storage.sample_only(loss.in_keys)  # as srl-train: only the keys the loss reads
    update = UpdateStep(
        loss, adam(loss.parameters(), lr=3e-4), updater=SoftUpdate(loss, tau=0.005),
        compile=compile,
    )  # fmt: skip

    def step() -> None:
        update(ds.sample().to(DEVICE))

    step.sample = ds.sample
    step.loss = loss
    return step


def study_update(path: Path, eager: bool = False, frames: int = 1):
    """The study's own update: ``srl.jobs.train.build`` on the lift features dataset with
    ``agent=crr_mc scale=cpu`` (its batch, nets, compile and precision), sampled through
    the trainer's own batch hook (``HandFrame`` and ``ReturnToGo`` included); ``eager``:
    the same uncompiled (to count its FLOPs); ``frames``: ``obs.policy_frames`` (above 1,
    the trainer's ``FrameHistory`` reads each row's earlier steps from the storage)."""
    from srl.config import compose
    from srl.data import Manifest
    from srl.jobs.train import build

    obs = Manifest.read(path).obs  # features, or both (a features policy on it)
    cfg = compose([
        "task=lift", f"obs={obs}", "obs.policy=features", "agent=crr_mc", "scale=cpu",
        "reward=gt", f"train.dataset={path}", "train.progress=false", "train.logger=none",
        f"train.gt_dir={tempfile.mkdtemp(prefix='crr_bench_gt_')}", f"device={DEVICE}",
        *(["train.compile=false"] if eager else []),
        *([f"obs.policy_frames={frames}"] if frames != 1 else []),
    ])  # fmt: skip
    trainer, _ = build(cfg, Path(tempfile.mkdtemp(prefix="crr_bench_run_")))
    hooks = trainer._process_optim_batch_ops
    update = trainer.optimization_stepper.update

    def sample():
        batch = None
        for op, kwargs in hooks:
            batch = op(batch, **kwargs)
        return batch

    def step() -> None:
        update(sample())

    step.sample = sample
    step.loss = update.loss_module
    step.batch = int(cfg.train.batch)
    step.config = {k: str(cfg.train[k]) for k in ("batch", "compile", "precision", "steps")}
    step.config["hidden_dims"] = list(cfg.agent.model.hidden_dims)
    step.config["policy_frames"] = frames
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
    ).create(device=f"cuda:{DEVICE.index or 0}" if DEVICE.type == "cuda" else False)  # fmt: skip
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
    sync()
    n, start = 0, time.perf_counter()
    while n < min_iters or time.perf_counter() - start < seconds:
        step()
        n += 1
    sync()
    return n / (time.perf_counter() - start)


def ratios(rounds: list[dict], num: str, den: str) -> list[float] | None:
    """Each round's ``num`` rate over its ``den`` rate (``None`` if either was not timed)."""
    if num not in rounds[0] or den not in rounds[0]:
        return None
    return [r[num] / r[den] for r in rounds]


def median(values: list[float] | None) -> float | None:
    return float(np.median(values)) if values else None


def autocast_bf16(step):
    """``step`` under ``torch.autocast(<device>, bfloat16)`` (d3rlpy's whole update)."""

    def wrapped() -> None:
        with torch.autocast(DEVICE.type, dtype=torch.bfloat16):
            step()

    return wrapped


def mm_peak(
    seconds: float = 2.0, n: int | None = None, dtype: torch.dtype = torch.float32
) -> float:
    n = n or (4096 if DEVICE.type == "cuda" else 1024)
    a, b = (torch.randn(n, n, dtype=dtype, device=DEVICE) for _ in range(2))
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


def conv_rate(batch: int, seconds: float) -> dict:
    """The pixel encoder's conv trunk alone, in bf16 autocast as the update runs it: forward
    and backward on a batch's images (s, both cameras), forward only on s' (the target);
    GFLOP counted at dispatch, over the time of one such pass."""
    encoder = PixelEncoder(precision="bf16").to(DEVICE)
    images = torch.randint(0, 256, (batch * 2, 64, 64, 3), dtype=torch.uint8, device=DEVICE)

    def trunk(x: torch.Tensor) -> torch.Tensor:
        x = encoder.shift(x.permute(0, 3, 1, 2))
        with autocast("bf16", DEVICE.type):
            return encoder.trunk(x.float().div_(255.0))

    def step() -> None:
        trunk(images).float().sum().backward()
        with torch.no_grad():
            trunk(images)

    return {"flops": flops_of(step), "per_s": rate(step, seconds)}


def case_steps(obs: str, batch: int, path: Path, args, have_d3rlpy: bool) -> dict:
    """The variants timed for one case, name -> step (each a fresh sample + one update)."""
    if obs == "study":
        study = study_update(path)
        d3 = d3rlpy_update(path, "features", study.batch) if have_d3rlpy else None
        return {"srl_study": study, "d3rlpy": d3}
    if obs == "study_history":  # its baseline: the same update with one frame
        return {
            "srl_study": study_update(path),
            "srl_study_history": study_update(path, frames=HISTORY_FRAMES),
        }
    steps = {"srl": srl_update(path, obs, batch)}
    if not args.no_compile:
        if obs == "features":
            steps["srl_compiled"] = srl_update(path, obs, batch, compile=True)
        steps["srl_bf16"] = srl_update(path, obs, batch, compile=True, precision="bf16")
    if have_d3rlpy:
        steps["d3rlpy"] = d3rlpy_update(path, obs, batch)
        if obs == "pixels":
            steps["d3rlpy_bf16"] = autocast_bf16(steps["d3rlpy"])
    return steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=8.0, help="per timed block")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--rounds", type=int, default=3, help="ABBA rounds per case (median speedup)")
    p.add_argument("--no-compile", action="store_true", help="skip the compiled srl rows")
    p.add_argument("--obs", choices=("features", "pixels", "study", "study_history"), action="append",
                   help="only these cases (repeatable; default: all)")  # fmt: skip
    p.add_argument("--batch", type=int, action="append",
                   help="only these batch sizes of the features and pixels cases (repeatable)")  # fmt: skip
    p.add_argument("--features", default=None,
                   help="the lift features (or both) dataset with ground-truth rewards to time on "
                        "(default: the first of FEATURES, FEATURES_FALLBACK; generated if neither)")  # fmt: skip
    p.add_argument("--device", default="cpu", help="cpu or cuda[:N] (default: cpu)")
    p.add_argument("--out", default="benchmarks/results/crr_updates.json")
    args = p.parse_args()
    global DEVICE
    DEVICE = torch.device(args.device)
    if DEVICE.type == "cuda" and not torch.cuda.is_available():
        p.error(f"--device {args.device}: no CUDA device here")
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
    cases = [("features", 256), ("features", 1024), ("pixels", 64), ("pixels", 256), ("study", 0),
             ("study_history", 0)]  # fmt: skip
    cases = [case for case in cases if args.obs is None or case[0] in args.obs]
    cases = [
        case
        for case in cases
        if args.batch is None or case[0].startswith("study") or case[1] in args.batch
    ]
    features, generated = (None, False)
    if args.features is not None:
        features = Path(args.features)
    elif any(obs in ("features", "study", "study_history") for obs, _ in cases):
        features, generated = features_dataset()
    load_before = os.getloadavg()[0]
    peak_before, bf16_peak_before = mm_peak(), mm_peak(dtype=torch.bfloat16)
    results = []
    for obs, batch in cases:
        path = pixels if obs == "pixels" else features
        steps = {k: v for k, v in case_steps(obs, batch, path, args, have_d3rlpy).items() if v}
        batch = getattr(steps.get("srl_study"), "batch", batch)
        compile_s = {}
        for name, step in steps.items():  # compiles (first call) outside the timed blocks
            start = time.perf_counter()
            step()
            compile_s[name] = time.perf_counter() - start
        # FLOPs are counted on the eager steps: the same maths, and a compiled step run
        # under the counter's dispatch mode recompiles into an entry that stays eager
        flops = {name: flops_of(step) for name, step in steps.items()
                 if name in ("srl", "d3rlpy")}  # fmt: skip
        if "srl_study" in steps:
            flops["srl_study"] = flops_of(study_update(path, eager=True))
        if "srl_study_history" in steps:
            flops["srl_study_history"] = flops_of(
                study_update(path, eager=True, frames=HISTORY_FRAMES)
            )
        for name in steps:
            if name.startswith("srl") and name not in flops:
                flops[name] = flops["srl"]  # compiled or bf16: the same matmuls
        seconds = args.seconds / (2 if obs == "pixels" and batch == 256 else 1)
        rounds = []
        for _ in range(args.rounds):  # each round ABBA over every variant: a, b, .., b, a
            order = [*steps, *reversed(steps)]
            r = {name: [] for name in steps}
            for name in order:
                r[name].append(rate(steps[name], seconds / 2))
            rounds.append({name: float(np.mean(v)) for name, v in r.items()})
        ups = {name: float(np.mean([r[name] for r in rounds])) for name in steps}
        row = {"obs": obs, "batch": batch, "updates_per_s": ups, "first_call_s": compile_s,
               "gflop_per_update": {k: v / 1e9 for k, v in flops.items()},
               "gflop_per_s": {k: ups[k] * v / 1e9 for k, v in flops.items()}}  # fmt: skip
        for name in steps:
            if name.startswith("srl") and hasattr(steps[name], "sample"):
                sample_rate = rate(steps[name].sample, seconds / 4)
                row.setdefault("sample_fraction", {})[name] = ups[name] / sample_rate
        # speedups: the median of the rounds' ratios (each round's rates share its load)
        for name in steps:
            if name.startswith("srl") and "d3rlpy" in steps:
                per_round = ratios(rounds, name, "d3rlpy")
                row.setdefault("speedup_vs_d3rlpy", {})[name] = median(per_round)
                row.setdefault("speedup_vs_d3rlpy_rounds", {})[name] = per_round
        if "d3rlpy_bf16" in steps and "srl_bf16" in steps:
            row["speedup_bf16_vs_d3rlpy_bf16"] = median(ratios(rounds, "srl_bf16", "d3rlpy_bf16"))
        if obs == "pixels" and "srl_bf16" in steps:
            conv = conv_rate(batch, seconds / 2)
            row["conv_bf16_gflop_per_s"] = conv["per_s"] * conv["flops"] / 1e9
        if obs.startswith("study"):
            row["study_config"] = steps["srl_study"].config
        if "srl_study_history" in steps:
            row["history_config"] = steps["srl_study_history"].config
            row["history_vs_one_frame"] = median(ratios(rounds, "srl_study_history", "srl_study"))
            print(f"study with policy_frames={HISTORY_FRAMES}: "
                  f"{row['history_vs_one_frame']:.2f}x the one-frame update rate")  # fmt: skip
        results.append(row)
        print(f"{obs:8s} batch {batch:5d}: " + ", ".join(
            f"{name} {value:.2f} upd/s" for name, value in ups.items()
        ) + "".join(
            f"; {name} {x:.2f}x d3rlpy" for name, x in row.get("speedup_vs_d3rlpy", {}).items()
        ) + "".join(
            f"; sampling {name} {x:.0%}" for name, x in row.get("sample_fraction", {}).items()
        ), flush=True)  # fmt: skip
    peak = (peak_before + mm_peak()) / 2
    bf16_peak = (bf16_peak_before + mm_peak(dtype=torch.bfloat16)) / 2
    for row in results:
        row["fraction_of_fp32_mm_peak"] = {k: v / peak for k, v in row["gflop_per_s"].items()}
        row["fraction_of_bf16_mm_peak"] = {k: v / bf16_peak for k, v in row["gflop_per_s"].items()}
        if "conv_bf16_gflop_per_s" in row:
            row["conv_fraction_of_bf16_mm_peak"] = row["conv_bf16_gflop_per_s"] / bf16_peak
            print(f"pixels batch {row['batch']}: conv trunk (bf16) "
                  f"{row['conv_bf16_gflop_per_s']:.0f} GFLOP/s, "
                  f"{row['conv_fraction_of_bf16_mm_peak']:.0%} of the bf16 peak")  # fmt: skip
    print(
        f"torch.mm peak ({DEVICE}, {args.threads} thread(s)): fp32 {peak:.1f} GFLOP/s, "
        f"bf16 {bf16_peak:.1f} GFLOP/s"
    )
    write_result(
        {
            "benchmark": "crr_updates", "device": str(DEVICE), "threads": args.threads,
            "device_name": torch.cuda.get_device_name(DEVICE) if DEVICE.type == "cuda" else None,
            "mm_peak_gflop_per_s": peak, "bf16_mm_peak_gflop_per_s": bf16_peak, "cases": results,
            "load_average_1min": [load_before, os.getloadavg()[0]],  # at start and end
            "features_dataset": str(features) if features else None,
            "features_dataset_generated": (
                f"{GENERATED_EPISODES} lift episodes generated by this run" if generated else None
            ),
            "note": (
                f"on {DEVICE}" if DEVICE.type == "cuda"
                else "CPU only; the 2 cores are shared with other jobs"
            ),
        },
        args.out,
    )  # fmt: skip


if __name__ == "__main__":
    main()
