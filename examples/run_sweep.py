"""Sweep the whole pipeline over reward methods and seeds, then report on the sweep.

    python examples/run_sweep.py --methods sqil,oril,tgr,tgr_i --seeds 0,1,2 --scale quick
    python examples/run_sweep.py --scale tiny --methods sqil,tgr --seeds 0,1 \
        supervision.probability=1.0 supervision.validation_fraction=0.2   # a minute

One Hydra multirun of `srl-pipeline` (generate, annotate, learn the reward, relabel,
train CRR, evaluate: one job per method and seed, all on one dataset), then `srl-report`
on its folder: a table with mean and confidence interval over seeds, return curves per
method, reward quality against return. Any other argument is passed to `srl-pipeline`
as a Hydra override (`hydra/launcher=parallel` runs the jobs side by side).
"""

import argparse
import subprocess
import sys
from pathlib import Path

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--methods", default="tgr,tgr_i", help="reward methods, comma-separated")
p.add_argument("--seeds", default="0,1", help="seeds, comma-separated")
p.add_argument("--task", default="lift")
p.add_argument("--scale", default="quick", help="tiny (seconds) | quick (minutes) | cpu | paper")
p.add_argument("--out", default="multirun/run_sweep", help="sweep, datasets and report go here")
p.add_argument("overrides", nargs="*", help="more srl-pipeline overrides, e.g. agent.optim.lr=1e-4")
args = p.parse_args()
out = Path(args.out).resolve()

# 1. The sweep: Hydra's -m runs one job per (method, seed). data.seed=0 pins the dataset's
#    seed, so every job reads the one dataset the first job generates (under out/data).
sweep = [
    sys.executable, "-m", "srl.cli.pipeline", "-m",  # the same as `srl-pipeline -m`
    f"task={args.task}", "obs=features", f"scale={args.scale}",
    f"reward={args.methods}", f"seed={args.seeds}", "data.seed=0",
    f"data.root={out / 'data'}", f"hydra.sweep.dir={out / 'sweep'}",
    "train.progress=false", *args.overrides,
]  # fmt: skip
print("$", " ".join(sweep[2:]))
subprocess.run(sweep, check=True)

# 2. Every job wrote <job dir>/<method>/result.json; srl-report reads them all.
report = [sys.executable, "-m", "srl.cli.report", str(out / "sweep"), "--out", str(out / "report")]
print("$", " ".join(report[2:]))
subprocess.run(report, check=True)

# 3. The table: one row per method, mean over seeds with a 95% confidence interval.
print((out / "report" / "report.md").read_text())
