"""Command-line entry points (Hydra apps). Only this package composes all of srl."""

import logging as _logging

_handlers = list(_logging.root.handlers)

# First of all: srl.envs sets up MUJOCO_GL before TorchRL or dm_control import mujoco,
# which fails on an unknown value with a bare RuntimeError (srl.envs.gl says what to do).
import srl.envs  # noqa: E402, F401

# dm_control logs through absl while it imports, and absl then gives the root logger a
# stderr handler (logging.basicConfig); Hydra adds its own, so each line would print twice
# (``--info defaults``). The console scripts' logging is Hydra's alone.
for _handler in [h for h in _logging.root.handlers if h not in _handlers]:
    _logging.root.removeHandler(_handler)
