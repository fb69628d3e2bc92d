"""Scripted experts that solve srl's tasks from privileged simulator state."""

from srl.envs.experts.base import Expert

__all__ = ["Expert"]
