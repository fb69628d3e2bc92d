"""Command-line entry points (Hydra apps). Only this package composes all of srl."""
