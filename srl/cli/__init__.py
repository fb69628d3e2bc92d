"""Command-line entry points (Hydra apps). Only this package composes all of srl."""

# First of all: srl.envs sets up MUJOCO_GL before TorchRL or dm_control import mujoco,
# which fails on an unknown value with a bare RuntimeError (srl.envs.gl says what to do).
import srl.envs  # noqa: F401
