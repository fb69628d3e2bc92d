"""The training bar in a log file (throttled, log lines above it) and the optional loggers
(their extras named when missing; W&B's project and mode from the config)."""

from __future__ import annotations

import logging
import sys
import time

import pytest

import srl.cli.train
import srl.trainers.offline
from srl.jobs.train import build, run_train
from tests.cli.hydra_main import run_main
from tests.trainers.test_run_guards import BASE
from tests.trainers.test_trainer import make_cfg


def test_the_bar_redraws_rarely_when_stderr_is_not_a_terminal(tmp_path, relabelled_dir, capsys):
    cfg = make_cfg(relabelled_dir, "train.progress=true", "train.steps=200", "train.eval_every=0")
    trainer, _ = build(cfg, tmp_path)
    trainer.register_op("post_steps", lambda: time.sleep(0.002))  # 200 updates over > 0.4 s
    trainer.train()
    err = capsys.readouterr().err
    assert "200/200" in err  # the bar ran to its end
    # tqdm's default (TorchRL's bar) redraws every 0.1 s, here at least 4 times
    assert err.count("\r") <= 3, err


def test_log_lines_land_above_the_bar_not_inside_it(tmp_path, relabelled_dir, capsys):
    handler = logging.StreamHandler(sys.stderr)  # a console handler, as Hydra's
    handler.setFormatter(logging.Formatter("%(message)s"))
    root = logging.getLogger()
    root.addHandler(handler)
    old_level = root.level
    root.setLevel(logging.INFO)
    cfg = make_cfg(relabelled_dir, "train.progress=true", "train.eval_every=0")
    try:
        run_train(cfg, tmp_path)
    finally:
        root.removeHandler(handler)
        root.setLevel(old_level)
    err = capsys.readouterr().err
    line = "step 12: success"  # the evaluation's log line, logged while the bar is drawn
    at = err.index(line)
    assert at == 0 or err[at - 1] in "\r\n", repr(err[max(0, at - 80) : at + 20])


@pytest.mark.parametrize("logger", ["tensorboard", "wandb"])
def test_a_logger_without_its_package_names_the_extra(
    tmp_path, relabelled_dir, monkeypatch, caplog, logger
):
    real = srl.trainers.offline.importlib.util.find_spec
    monkeypatch.setattr(
        srl.trainers.offline.importlib.util,
        "find_spec",
        lambda name, *a: None if name == logger else real(name, *a),
    )
    args = [*BASE, f"train.dataset={relabelled_dir}", f"hydra.run.dir={tmp_path}"]
    code = run_main(srl.cli.train.main, [*args, f"train.logger={logger}"], monkeypatch)
    assert code == 2
    assert f'needs the {logger} package, which is not installed: pip install -e ".[{logger}]"' in (
        caplog.text
    )


def test_wandb_gets_the_project_and_mode_of_the_config(tmp_path, monkeypatch):
    seen = {}

    class FakeWandb:
        def __init__(self, **kwargs):
            seen.update(kwargs)

    import torchrl.record.loggers

    monkeypatch.setattr(srl.trainers.offline.importlib.util, "find_spec", lambda name: object())
    monkeypatch.setattr(torchrl.record.loggers, "WandbLogger", FakeWandb)
    srl.trainers.offline.make_logger("wandb", tmp_path, project="srl-lift", mode="online")
    assert seen["project"] == "srl-lift" and seen["mode"] == "online" and not seen["offline"]
    srl.trainers.offline.make_logger("wandb", tmp_path)
    assert seen["project"] is None and seen["mode"] == "offline" and seen["offline"]
    with pytest.raises(ValueError, match="train.wandb_mode='cloud' is not allowed"):
        srl.trainers.offline.TrainConfig(dataset="x", wandb_mode="cloud")
