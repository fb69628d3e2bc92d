"""One whole study run on one core: srl-train's study configuration, training plus its evaluations.

The study (issue 19) trains about a hundred policies, each one ``srl-train`` run of
``agent=crr_mc scale=cpu`` (30k updates at batch 512, compiled, bf16, an evaluation of 20
episodes every 5000 updates) and one report evaluation of 50 episodes (``srl-eval``). This
benchmark runs one such run in this process, pinned to one core with one torch thread, on
the lift features dataset with ground-truth rewards, and times it from ``build`` to the end
of the report evaluation (compile included). Target: at most 10 minutes.

Baseline, measured in the same run: the same configuration eager and in fp32 (srl-train's
update before this issue's work, ``train.compile=false train.precision=fp32``), timed
over ``--baseline-steps`` updates after a warm-up; its whole-run time is projected as
``30000 / rate`` plus the evaluations' time measured in the study run.

    python benchmarks/study_run.py [--task lift] [--baseline-steps 2000] [--core 0]
    python benchmarks/study_run.py --task box --override 'agent.model.hidden_dims=[512,512,512]'

Needs ``data/<task>-features-cpu-seed0`` (``srl-generate task=<task> obs=features
scale=cpu``). Writes ``benchmarks/results/study_run.json``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import tempfile
import time
import warnings
from pathlib import Path

import torch
from common import write_result


def compose_run(task: str, dataset: Path, gt_dir: Path, overrides: list[str]):
    from srl.config import compose

    return compose([
        f"task={task}", "obs=features", "agent=crr_mc", "scale=cpu", "reward=gt", "seed=0",
        f"train.dataset={dataset}", f"train.gt_dir={gt_dir}", "train.progress=false",
        "train.threads=1", *overrides,
    ])  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="lift")
    p.add_argument("--baseline-steps", type=int, default=2000)
    p.add_argument("--core", type=int, default=0, help="the CPU core to pin to")
    p.add_argument(
        "--override",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an srl-train override of the study run and its baseline, e.g. "
        "'agent.model.hidden_dims=[512,512,512]' (recorded)",
    )
    p.add_argument("--out", default="benchmarks/results/study_run.json")
    args = p.parse_args()
    warnings.filterwarnings("ignore")
    os.sched_setaffinity(0, {args.core})
    torch.set_num_threads(1)
    from srl.jobs.evaluate import evaluate_run
    from srl.jobs.train import build, save_run_config
    from srl.rewards.relabel import ground_truth_relabelled

    dataset = Path(f"data/{args.task}-features-cpu-seed0")
    if not (dataset / "manifest.json").is_file():
        raise SystemExit(f"no {dataset}: srl-generate task={args.task} obs=features scale=cpu")
    tmp = Path(tempfile.mkdtemp(prefix="study_run_"))
    gt_dir = tmp / "gt"
    ground_truth_relabelled(dataset, gt_dir)  # made once, as the study's runner does
    load_before = os.getloadavg()[0]

    # the study run: build, train with its evaluations, then the 50-episode report
    cfg = compose_run(args.task, dataset, gt_dir, args.override)
    run_dir = tmp / "study"
    start = time.perf_counter()
    trainer, agent = build(cfg, run_dir)
    save_run_config(cfg, run_dir)
    eval_seconds = []
    hooks = importlib.import_module("srl.trainers.hooks")
    evaluate = hooks.evaluate

    def timed_evaluate(*a, **k):  # the training evaluations' time (srl.trainers.Evaluation)
        before = time.perf_counter()
        out = evaluate(*a, **k)
        eval_seconds.append(time.perf_counter() - before)
        return out

    hooks.evaluate = timed_evaluate
    evaluation = trainer.evaluation
    first = {}
    trainer.register_op("post_optim", lambda: first.setdefault("t", time.perf_counter()))
    trainer.train()
    hooks.evaluate = evaluate
    torch.save(agent.loss.state_dict(), run_dir / "final.pt")
    trained = time.perf_counter()
    report = evaluate_run(run_dir, episodes=50, seed=1000)
    end = time.perf_counter()
    steps = int(cfg.train.steps)
    study = {
        "config": {k: str(cfg.train[k]) for k in ("steps", "batch", "compile", "precision")}
        | {"hidden_dims": list(cfg.agent.model.hidden_dims), "task": args.task},
        "wall_s": end - start, "train_with_evaluations_s": trained - start,
        "first_update_s": first["t"] - start, "evaluations_s": eval_seconds,
        "report_evaluation_s": end - trained, "report_success_rate": report["success_rate"],
        "training_success_rates": [h["success_rate"] for h in evaluation.history],
    }  # fmt: skip
    updates_s = study["train_with_evaluations_s"] - study["first_update_s"] - sum(eval_seconds)
    study["updates_per_s"] = steps / updates_s
    print(
        f"study run ({args.task}, {steps} updates, batch {cfg.train.batch}, compiled bf16, one "
        f"core): {study['wall_s'] / 60:.1f} min in all ({study['updates_per_s']:.1f} upd/s, "
        f"first update {study['first_update_s']:.0f} s, evaluations {sum(eval_seconds):.0f} s, "
        f"report {study['report_evaluation_s']:.0f} s); target <= 10 min",
        flush=True,
    )

    # the baseline: eager fp32, the same nets and batch
    base_cfg = compose_run(  # the study run's overrides (its nets), then the baseline's own
        args.task, dataset, gt_dir,
        [*args.override, "train.compile=false", "train.precision=fp32", "train.eval_every=0",
         f"train.steps={args.baseline_steps + 100}", "train.checkpoint_every=1000000"],
    )  # fmt: skip
    trainer, _ = build(base_cfg, tmp / "baseline")
    trainer.evaluation = None
    trainer._post_steps_ops = [
        (op, kw) for op, kw in trainer._post_steps_ops
        if type(getattr(op, "__self__", op)).__name__ != "Evaluation"
    ]  # fmt: skip
    stamps = []
    trainer.register_op("post_optim", lambda: stamps.append(time.perf_counter()))
    trainer.train()
    base_rate = args.baseline_steps / (stamps[-1] - stamps[99])
    projected = steps / base_rate + sum(eval_seconds) + study["report_evaluation_s"]
    print(
        f"baseline (eager fp32, same run): {base_rate:.1f} upd/s, a whole run projected at "
        f"{projected / 60:.1f} min; speedup of the updates {study['updates_per_s'] / base_rate:.2f}x",
        flush=True,
    )
    write_result(
        {
            "benchmark": "study_run", "device": "cpu", "core": args.core, "task": args.task,
            "study": study, "overrides": args.override,
            "baseline": {"config": "train.compile=false train.precision=fp32",
                         "updates_per_s": base_rate, "projected_wall_s": projected,
                         "timed_updates": args.baseline_steps},
            "speedup_updates": study["updates_per_s"] / base_rate,
            "target_wall_s": 600, "meets_target": study["wall_s"] <= 600,
            "load_average_1min": [load_before, os.getloadavg()[0]],
            "note": "CPU only; the other core ran other jobs",
        },
        args.out,
    )  # fmt: skip


if __name__ == "__main__":
    main()
