"""Dataset generation: the behaviour mix in TorchRL collector workers, written resumably.

Worker ``w`` of ``n`` generates episodes ``w, w + n, ...`` (each a pure function of the
dataset seed and its index, see :mod:`srl.data.behaviour`); the parent reassembles
whole episodes from the collector's batches by their ``behaviour_episode`` index and
hands them to a :class:`~srl.data.writer.ShardWriter`. Killed and run again with the same
configuration, generation resumes from the episodes already on disk and yields the same
dataset, byte for byte, as an uninterrupted run (see :mod:`srl.data.writer` for damaged
shards). A worker that fails stops the run with its error (:class:`WorkerError`).
"""

from __future__ import annotations

import functools
import gc
import json
import logging
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch
from tqdm import tqdm

from srl.data.behaviour import BEHAVIOUR_KEYS, BehaviourConfig, BehaviourMix, BehaviourPolicy
from srl.data.portable import LEVEL, arithmetic, portable_workers, unpinned
from srl.data.schema import MANIFEST, Manifest, observation_keys
from srl.data.storage import DatasetError, read_manifest
from srl.data.writer import ShardWriter, episode_record
from srl.envs import make_env

log = logging.getLogger(__name__)
#: Where the workers run: processes on this machine, or TorchRL's Ray collector.
BACKENDS = ("local", "ray")
# Fields of GenerateConfig that change how a dataset is written, never what it holds.
# ``portable`` is one of them: it makes other bytes only on a CPU above the pinned level, and
# the manifest's ``arithmetic`` records it.
_HOW = ("frames_per_batch", "shard_steps", "backend", "ray", "portable")


@dataclass
class GenerateConfig:
    """Everything that decides a dataset's content (and so its resume compatibility)."""

    task: str
    obs: str
    episodes: int
    seed: int = 0
    workers: int = 2
    image_size: int = 64
    max_steps: int = 400
    steps_after_success: int = 20
    success_hold: int = 5
    behaviour: BehaviourConfig = field(default_factory=BehaviourConfig)
    frames_per_batch: int = 200
    shard_steps: int = 20000
    backend: str = "local"
    ray: dict = field(default_factory=dict)
    #: Workers pinned to portable arithmetic (:mod:`srl.data.portable`): the same bytes from
    #: the same settings on any x86-64 CPU with AVX2. ``False`` lets them use the CPU's own
    #: kernels, and ``workers=1`` run in this process (e.g. to step through it in a debugger).
    portable: bool = True

    def __post_init__(self) -> None:
        for key, low in (("episodes", 1), ("workers", 1), ("frames_per_batch", 1)):
            if getattr(self, key) < low:
                raise ValueError(f"{key} must be >= {low}, got {getattr(self, key)}.")
        if self.backend not in BACKENDS:
            raise ValueError(
                f"generate.backend={self.backend!r} is not allowed; choose one of: "
                f"{', '.join(BACKENDS)}."
            )

    def content(self) -> dict:
        """The fields that change the data (not how, or how fast, it is written)."""
        data = asdict(self)
        for key in _HOW:
            data.pop(key)
        return data


def _worker_env(cfg: GenerateConfig, worker: int, first_episode: int):
    if cfg.portable and (found := unpinned()):
        raise RuntimeError(
            f"generation worker {worker} runs {' and '.join(found)} with kernels above "
            f"{LEVEL}, so its dataset would hold other bytes than the same settings give on "
            "another CPU. Its process did not start with srl.data.portable.PORTABLE_ENV "
            "(a Ray cluster started elsewhere: give those variables in its runtime_env); "
            "or set generate.portable=false to generate with this CPU's own arithmetic."
        )
    mix = BehaviourMix(
        cfg.task, seed=cfg.seed, total_episodes=cfg.episodes, first_episode=first_episode,
        stride=cfg.workers, config=cfg.behaviour,
    )  # fmt: skip
    return make_env(
        cfg.task, obs=cfg.obs, seed=cfg.seed + worker, image_size=cfg.image_size,
        max_steps=cfg.max_steps, steps_after_success=cfg.steps_after_success,
        success_hold=cfg.success_hold, behaviour=mix,
        render_threads=1 if cfg.workers > 1 else None,
    )  # fmt: skip


class WorkerError(RuntimeError):
    """A collector worker failed (building its env, or stepping it); the run stopped."""


def generate(
    cfg: GenerateConfig, dest: str | Path, *, progress: bool = True, stats: dict | None = None
) -> Manifest:
    """Generates (or resumes, or finds already finished) the dataset at ``dest``.

    ``stats``, if given, receives the collection timing: ``steps`` collected and
    ``seconds`` taken after the first batch (worker start-up excluded), as the progress
    bar's steps/s counts them.
    """
    dest = Path(dest)
    if (dest / MANIFEST).is_file():
        try:
            manifest = read_manifest(dest)
        except DatasetError as error:
            raise ValueError(
                f"{dest} holds a dataset this srl cannot read ({error}) Delete it to generate "
                "it again."
            ) from error
        if manifest.generator == json.loads(json.dumps(cfg.content())):
            log.info("%s is already complete", dest)
            return manifest
        raise ValueError(
            f"{dest} holds a dataset made with another configuration; delete it first."
        )
    writer = ShardWriter(dest, shard_steps=cfg.shard_steps, plan=cfg.content())
    done = writer.completed()
    remaining = [i for i in range(cfg.episodes) if i not in done]
    if remaining:
        _collect(cfg, writer, done, progress=progress, stats={} if stats is None else stats)
    return writer.finalise(
        task=cfg.task, obs=cfg.obs, generator=cfg.content(), arithmetic=arithmetic(cfg.portable)
    )


def _start_collector(cfg: GenerateConfig, factories: list, policy):
    """:func:`_make_collector`, with a worker's failure to start raised as a WorkerError."""
    try:
        with portable_workers(cfg.portable):  # the workers it starts load numpy and torch pinned
            return _make_collector(cfg, factories, policy)
    except Exception as error:  # TorchRL re-raises the worker's own exception type
        _release(error)
        raise WorkerError(
            f"a collector worker failed while starting: {type(error).__name__}: {error}"
        ) from error


def _batches(collector):
    """The collector's batches; a worker failing mid-run raises a WorkerError."""
    iterator = iter(collector)
    while True:
        try:
            data = next(iterator)
        except StopIteration:
            return
        except Exception as error:
            del iterator, collector
            _release(error)
            raise WorkerError(
                f"a collector worker failed: {error} (its own traceback is printed above)"
            ) from error
        yield data


def _release(error: BaseException) -> None:
    """Drops the collector that ``error``'s traceback holds, and collects it now.

    Left to the interpreter's exit, the finaliser of a TorchRL collector whose worker
    failed (its weight-sync scheme's ``shutdown``) waits forever for a thread to start.
    """
    traceback.clear_frames(error.__traceback__)
    gc.collect()


def _make_collector(cfg: GenerateConfig, factories: list, policy):
    """A collector over ``factories``: its batches are flat streams of one or more workers."""
    from torchrl.collectors import Collector, MultiSyncCollector

    if cfg.backend == "ray":
        from torchrl.collectors.distributed import RayCollector

        options = dict(cfg.ray)
        # RayCollector stops at once with total_frames=-1 (TorchRL 0.14), so give it a bound
        # no run reaches: every episode at its step cap, plus a batch per worker.
        bound = cfg.episodes * cfg.max_steps + cfg.workers * cfg.frames_per_batch
        return RayCollector(
            factories, policy, frames_per_batch=cfg.frames_per_batch, total_frames=bound,
            sync=False, ray_init_config=options.pop("init", None),
            remote_configs=options.pop("remote", None), **options,
        )  # fmt: skip
    if cfg.workers == 1 and not cfg.portable:  # in this process, whose libraries are loaded
        return Collector(
            factories[0], policy, frames_per_batch=cfg.frames_per_batch, total_frames=-1
        )
    return MultiSyncCollector(
        factories, policy, frames_per_batch=cfg.frames_per_batch * cfg.workers,
        total_frames=-1, cat_results="stack",
    )  # fmt: skip


def _worker_streams(data, workers: int):
    """Splits a collector batch into ``(worker, stream)`` pairs of consecutive steps.

    Worker ``w`` runs episodes ``w, w + workers, ...``, so a stream's first episode index
    says whose it is, whichever backend stacked or interleaved the batches.
    """
    for stream in data.reshape(-1, data.shape[-1]).unbind(0):
        yield int(stream.get("behaviour_episode").reshape(-1)[0]) % workers, stream


def _collect(
    cfg: GenerateConfig, writer: ShardWriter, done: set[int], *, progress: bool, stats: dict
) -> None:
    # Each worker resumes at the first episode of its own sequence not yet on disk.
    firsts = []
    for w in range(cfg.workers):
        k = w
        while k in done:
            k += cfg.workers
        firsts.append(k)
    factories = [functools.partial(_worker_env, cfg, w, firsts[w]) for w in range(cfg.workers)]
    keys = (*observation_keys(cfg.obs), "action", "expert_action", *BEHAVIOUR_KEYS[1:], "next")
    pending: list[list] = [[] for _ in range(cfg.workers)]  # partial episodes, per worker
    solved = written = 0  # over the episodes this run writes
    todo = cfg.episodes - len(done)
    bar = tqdm(total=todo, desc=f"generating {cfg.task}", unit="episode", disable=not progress)
    collector = _start_collector(cfg, factories, BehaviourPolicy())
    steps, start = 0, None
    try:
        for data in _batches(collector):
            if start is None:  # the clock starts once the workers are up
                start = time.perf_counter()
            else:
                steps += data.numel()
            for w, stream in _worker_streams(data, cfg.workers):
                for index, rollout in _complete_episodes(stream.select(*keys), pending[w]):
                    if index >= cfg.episodes or index in done:
                        continue
                    writer.add(
                        index,
                        episode_record(rollout, observation_keys(cfg.obs), BEHAVIOUR_KEYS[1:]),
                    )
                    done.add(index)
                    solved += int(rollout.get(("next", "solved"))[-1])
                    written += 1
                    bar.update()
                    bar.set_postfix(
                        steps_per_s=f"{steps / max(time.perf_counter() - start, 1e-9):.0f}",
                        success=f"{solved / written:.0%}",
                    )
            if len(done) >= cfg.episodes:
                break
    finally:
        if start is not None:
            stats.update(steps=steps, seconds=time.perf_counter() - start)
        collector.shutdown()
        bar.close()
        del collector  # collected now, not at exit (see _release)
        gc.collect()
    writer.flush()


def _complete_episodes(stream, pending: list):
    """Yields ``(episode index, rollout)`` for each episode that ends in ``stream``."""
    index = stream.get("behaviour_episode").reshape(-1)
    done = stream.get(("next", "done")).reshape(-1)
    start = 0
    for t in range(stream.shape[0]):
        if done[t] or t == stream.shape[0] - 1 or index[t + 1] != index[t]:
            chunk = stream[start : t + 1]
            if pending and int(pending[0].get("behaviour_episode")[0]) != int(index[t]):
                pending.clear()  # a fragment of an episode that never finished
            pending.append(chunk)
            if done[t]:
                rollout = torch.cat(pending) if len(pending) > 1 else pending[0]
                pending.clear()
                yield int(index[t]), rollout
            start = t + 1
