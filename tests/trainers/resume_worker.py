"""``srl-train`` in a subprocess that SIGKILLs itself after update ``KILL_AT`` (if set).

Run by tests/trainers/test_resume.py: ``python resume_worker.py <hydra overrides>``.
"""

from __future__ import annotations

import os
import signal

from srl.cli.train import main
from srl.jobs import train

KILL_AT = int(os.environ.get("SRL_TEST_KILL_AT", "0"))
_build = train.build


def build(cfg, run_dir, *, extra_hooks=()):
    trainer, agent = _build(cfg, run_dir, extra_hooks=extra_hooks)
    if KILL_AT:

        def kill() -> None:
            if trainer._optim_count == KILL_AT:
                os.kill(os.getpid(), signal.SIGKILL)

        trainer.register_op("post_steps", kill)
    return trainer, agent


train.build = build

if __name__ == "__main__":
    main()
