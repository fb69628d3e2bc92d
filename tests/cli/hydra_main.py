"""Runs a console script's main in this process, as the shell would, for its exit code."""

from __future__ import annotations

import sys

import hydra._internal.logging_config


def run_main(main, args: list[str], monkeypatch, prog: str = "srl") -> int:
    """``main()`` with ``sys.argv = [prog, *args]``; returns its exit code (0 when it returns).

    Hydra's logging setup is skipped (it would close pytest's capture handlers): what the
    job logs reaches the root logger, so ``caplog`` reads it.
    """
    monkeypatch.setattr(sys, "argv", [prog, *args])
    monkeypatch.setattr(hydra._internal.logging_config, "configure_logging", lambda config: None)
    try:
        result = main()
    except SystemExit as stop:
        return stop.code if isinstance(stop.code, int) else 1
    return result if isinstance(result, int) else 0
