"""The on-disk layout of a trajectory dataset: its keys, dtypes and shapes, and the manifest.

A dataset directory holds::

    manifest.json        schema version, task, counts, keys, each file's size and sha256
    steps/               one raw array file per key, one row per step (TorchRL's TED layout)
    final/               the same, one row per episode: its last next-observation
    episodes/            the same, one row per episode: start, length, plan info

Each key is one headerless file, ``<part>/<key path>.memmap``; its dtype and per-row shape
are in the manifest, which nothing else may contradict or add to (no pickles, no metadata
a loader would follow).

Observations are stored once: the next observation of step t is row t + 1 of the same
episode, or ``final`` for the episode's last step; it is rebuilt at sampling.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from srl.envs.layout import (
    FEATURES_KEY,
    HAND_FRAME_KEY,
    OBS_KEYS,
    PIXEL_KEYS,
    PROPRIO_DIM,
    PROPRIO_KEY,
)

# 2: per-file sizes and sha256 in the manifest, no tensordict meta.json in the parts.
SCHEMA_VERSION = 2
MANIFEST = "manifest.json"

#: Keys only the annotation simulator and the metrics may read.
HIDDEN_KEYS = ("gt_success",)
FLOAT_OBS_KEYS = (PROPRIO_KEY, FEATURES_KEY)

#: The dtype of every key srl writes, in whichever part it is stored (the manifest's
#: spelling of nested keys). A manifest that gives another dtype for one of these is
#: refused: a flip to a dtype of the same item size (int64 <-> float64) would read garbage.
KEY_DTYPES = {
    **dict.fromkeys(PIXEL_KEYS, "uint8"),
    PROPRIO_KEY: "float32",
    FEATURES_KEY: "float32",
    HAND_FRAME_KEY: "float32",
    "action": "float32",
    "expert_action": "float32",
    "step_count": "int64",
    "episode": "int64",
    "gt_success": "bool",
    "next.done": "bool",
    "next.terminated": "bool",
    "next.truncated": "bool",
    "next.reward": "float32",
    # episodes/
    "start": "int64",
    "length": "int64",
    "generator_index": "int64",
    "gt_solved": "bool",
    # srl.data.behaviour.BEHAVIOUR_KEYS
    "behaviour_action": "float32",
    "behaviour_code": "int64",
    "behaviour_push": "bool",
    "behaviour_variant": "int64",
    "behaviour_episode": "int64",
}
#: The per-row shape of the keys whose shape srl fixes, ``None`` where a size is free (the
#: image size, the task's feature size, the action size): a reshape that keeps the bytes per
#: row would otherwise read as garbage.
KEY_SHAPES = {
    **dict.fromkeys(PIXEL_KEYS, (None, None, 3)),
    PROPRIO_KEY: (PROPRIO_DIM,),
    FEATURES_KEY: (None,),
    HAND_FRAME_KEY: (None,),
    "action": (None,),
    "expert_action": (None,),
    "behaviour_action": (None,),
    **dict.fromkeys(("step_count", "episode", "start", "length", "generator_index"), ()),
    "gt_solved": (),
    **dict.fromkeys(("gt_success", "next.done", "next.terminated", "next.truncated"), (1,)),
    "next.reward": (1,),
    **dict.fromkeys(
        ("behaviour_code", "behaviour_push", "behaviour_variant", "behaviour_episode"), (1,)
    ),
}


def shape_matches(shape: tuple[int, ...], expected: tuple[int | None, ...]) -> bool:
    """``shape`` has ``expected``'s rank and its sizes where they are not ``None``."""
    return len(shape) == len(expected) and all(e in (None, n) for n, e in zip(shape, expected))


def describe_shape(expected: tuple[int | None, ...]) -> str:
    """``(None, None, 3)`` -> ``"[H, W, 3]"``-like: ``"[*, *, 3]"`` (``*``: any size)."""
    return "[" + ", ".join("*" if e is None else str(e) for e in expected) + "]"


#: Keys each part must hold (besides the observation keys of its ``obs`` in steps/ and final/).
REQUIRED_KEYS = {"steps": ("episode", "next.done"), "final": (), "episodes": ("start", "length")}


def key_file(part: str, key: str) -> str:
    """Where ``key`` of ``part`` lives, relative to the dataset: ``steps/next/reward.memmap``."""
    return "/".join((part, *key.split("."))) + ".memmap"


def observation_keys(obs: str) -> tuple[str, ...]:
    """The observation keys a dataset generated with ``obs`` stores (:mod:`srl.envs.layout`)."""
    return OBS_KEYS[obs]


@dataclass(frozen=True)
class KeySpec:
    """dtype and per-row shape of one stored key."""

    dtype: str
    shape: tuple[int, ...]

    @classmethod
    def of(cls, tensor: torch.Tensor) -> KeySpec:
        return cls(str(tensor.dtype).removeprefix("torch."), tuple(tensor.shape[1:]))

    def matches(self, tensor: torch.Tensor) -> bool:
        return KeySpec.of(tensor) == self


@dataclass
class Manifest:
    """What a finalised dataset claims about itself; written last, atomically."""

    task: str
    obs: str
    episodes: int
    steps: int
    success_fraction: float
    content_hash: str
    keys: dict[str, dict[str, KeySpec]]  # part ("steps", "final", "episodes") -> key -> spec
    # key_file(part, key) -> {"bytes": exact size, "sha256": hex digest}, for every key
    files: dict[str, dict] = field(default_factory=dict)
    generator: dict = field(default_factory=dict)
    schema_version: int = SCHEMA_VERSION
    # How the generator's workers did their arithmetic (srl.data.portable.arithmetic): the
    # pinned CPU level, the CPU and the library versions. {} in datasets made before it.
    arithmetic: dict = field(default_factory=dict)

    def write(self, directory: Path) -> None:
        data = asdict(self)
        (Path(directory) / MANIFEST).write_text(json.dumps(data, indent=2))

    @classmethod
    def read(cls, directory: Path) -> Manifest:
        data = json.loads((Path(directory) / MANIFEST).read_text())
        data["keys"] = {
            part: {key: KeySpec(spec["dtype"], tuple(spec["shape"])) for key, spec in keys.items()}
            for part, keys in data["keys"].items()
        }
        return cls(**data)
