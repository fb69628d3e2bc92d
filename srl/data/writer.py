"""Writing a dataset: complete episodes into shards, then one atomic finalisation.

While generating, complete episodes go to ``<dest>.partial/shard_NNNNN/``; a shard counts
only once its ``COMPLETE`` marker exists, so a killed run loses at most the shard it was
writing. Running again resumes from the completed episodes. ``finalise`` merges the
shards, in episode order, into ``<dest>.tmp/``, writes the manifest last and renames the
directory to ``<dest>``: a dataset directory with a manifest is always whole.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase

from srl.data.schema import Manifest, observation_keys
from srl.data.storage import PARTS, content_hash, specs_of

COMPLETE = "COMPLETE"
_DONE_KEYS = ("done", "terminated", "truncated")


def episode_record(rollout: TensorDictBase, obs_keys: tuple[str, ...], extra_keys=()) -> dict:
    """Splits one env episode ``[T]`` into its stored rows, final observation and info.

    The env's reward (its ground-truth success) becomes the hidden ``gt_success``; the
    stored reward is zero until a reward model relabels the dataset.
    """
    nxt = rollout.get("next")
    length = rollout.shape[0]
    success = nxt.get("success").reshape(length, 1)
    rows = rollout.select(*obs_keys, "action", "expert_action", *extra_keys).clone()
    rows.set("step_count", torch.arange(length))
    rows.set("gt_success", success.clone())
    rows.set("next", nxt.select(*_DONE_KEYS).clone())
    rows.set(("next", "reward"), torch.zeros(length, 1))
    final = nxt[-1:].select(*obs_keys).clone()
    info = TensorDict(
        {"length": torch.tensor([length]), "gt_solved": nxt.get("solved")[-1:].reshape(1)},
        batch_size=[1],
    )
    return {"steps": rows, "final": final, "episodes": info}


class ShardWriter:
    """Buffers complete episodes and writes them to numbered shards.

    Args:
        dest: the dataset directory to be; shards go to ``<dest>.partial``.
        shard_steps: flush a shard once this many steps are buffered.
    """

    def __init__(self, dest: Path, *, shard_steps: int = 20000) -> None:
        self.dest = Path(dest)
        self.partial = Path(f"{dest}.partial")
        self.partial.mkdir(parents=True, exist_ok=True)
        self.shard_steps = shard_steps
        self._buffer: list[tuple[int, dict]] = []
        self._drop_incomplete()

    def _drop_incomplete(self) -> None:
        for shard in self.partial.glob("shard_*"):
            if not (shard / COMPLETE).is_file():
                shutil.rmtree(shard)

    def shards(self) -> list[Path]:
        return sorted(s for s in self.partial.glob("shard_*") if (s / COMPLETE).is_file())

    def completed(self) -> set[int]:
        """Generator indices of the episodes already written."""
        done: set[int] = set()
        for shard in self.shards():
            done.update(json.loads((shard / COMPLETE).read_text())["episodes"])
        return done

    def add(self, index: int, record: dict) -> None:
        self._buffer.append((index, record))
        if sum(r["steps"].shape[0] for _, r in self._buffer) >= self.shard_steps:
            self.flush()

    def flush(self) -> None:
        if not self._buffer:
            return
        number = len(list(self.partial.glob("shard_*")))
        shard = self.partial / f"shard_{number:05d}"
        for part in PARTS:
            tds = [record[part] for _, record in self._buffer]
            torch.cat(tds).memmap(shard / part)
        indices = [index for index, _ in self._buffer]
        # Written last: the shard exists for readers only once this file does.
        (shard / COMPLETE).write_text(json.dumps({"episodes": indices}))
        self._buffer.clear()

    def finalise(self, *, task: str, obs: str, generator: dict) -> Manifest:
        """Merges every shard into ``dest`` atomically and returns the manifest."""
        self.flush()
        shards = self.shards()
        if not shards:
            raise RuntimeError(f"{self.partial}: no complete episode to finalise.")
        parts = {p: [TensorDict.load_memmap(s / p) for s in shards] for p in PARTS}
        # (generator index, shard, position in shard), in generator order.
        where = sorted(
            (index, shard, pos)
            for shard, path in enumerate(shards)
            for pos, index in enumerate(json.loads((path / COMPLETE).read_text())["episodes"])
        )
        starts = [torch.cumsum(ep.get("length"), 0) - ep.get("length") for ep in parts["episodes"]]
        episodes = torch.cat([parts["episodes"][shard][pos : pos + 1] for _, shard, pos in where])
        episodes.set("generator_index", torch.tensor([index for index, _, _ in where]))
        episodes.set("start", torch.cumsum(episodes.get("length"), 0) - episodes.get("length"))
        total = int(episodes.get("length").sum())

        tmp = Path(f"{self.dest}.tmp")
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        template = parts["steps"][0][:1].clone()
        template.set("episode", torch.zeros(1, dtype=torch.long))
        steps = template.expand(total).clone().memmap_like(tmp / "steps")
        final = parts["final"][0][:1].expand(len(where)).clone().memmap_like(tmp / "final")
        for new_id, (_, shard, pos) in enumerate(where):
            start, length = (
                int(starts[shard][pos]),
                int(parts["episodes"][shard].get("length")[pos]),
            )
            cursor = int(episodes.get("start")[new_id])
            chunk = parts["steps"][shard][start : start + length].clone()
            chunk.set("episode", torch.full((length,), new_id, dtype=torch.long))
            steps[cursor : cursor + length] = chunk
            final[new_id] = parts["final"][shard][pos]
        episodes = episodes.memmap(tmp / "episodes")

        named = [("steps", steps), ("final", final), ("episodes", episodes)]
        manifest = Manifest(
            task=task,
            obs=obs,
            episodes=len(where),
            steps=total,
            success_fraction=episodes.get("gt_solved").float().mean().item(),
            content_hash=content_hash(named),
            keys={part: specs_of(td) for part, td in named},
            generator=generator,
        )
        missing = set(observation_keys(obs)) - set(manifest.keys["steps"])
        if missing:
            raise RuntimeError(f"episodes lack the observation keys {sorted(missing)}")
        manifest.write(tmp)  # last: a directory with a manifest is complete
        if self.dest.exists():
            shutil.rmtree(self.dest)
        tmp.rename(self.dest)
        shutil.rmtree(self.partial)
        return manifest
