"""Portable arithmetic: generation's workers start with numpy and torch pinned to
x86-64-v3, whatever this process loaded, and the manifest says how its data was made."""

from __future__ import annotations

import multiprocessing
import os

import pytest

from srl.data import generate as generate_module
from srl.data import portable
from srl.data.generate import GenerateConfig, generate
from srl.data.portable import LEVEL, PORTABLE_ENV, arithmetic, portable_workers, unpinned

PINNABLE = portable._pinnable()  # x86-64 with AVX2 and FMA
CFG = dict(task="lift", obs="features", episodes=2, max_steps=30, frames_per_batch=30)


def _child(queue) -> None:
    queue.put(({key: os.environ.get(key) for key in PORTABLE_ENV}, unpinned()))


def _spawned() -> tuple[dict, list]:
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    process = context.Process(target=_child, args=(queue,))
    process.start()
    result = queue.get(timeout=120)
    process.join()
    return result


@pytest.mark.skipif(not PINNABLE, reason="the pinned level is x86-64 with AVX2 and FMA")
def test_a_worker_started_in_portable_workers_loads_its_libraries_pinned(monkeypatch):
    monkeypatch.setenv("ATEN_CPU_CAPABILITY", "default")  # the user's own, restored after
    monkeypatch.delenv("OPENBLAS_CORETYPE", raising=False)
    with portable_workers():
        env, found = _spawned()
    assert env == PORTABLE_ENV
    assert found == []  # on a CPU with AVX-512, numpy and torch would run its kernels
    assert os.environ["ATEN_CPU_CAPABILITY"] == "default"
    assert "OPENBLAS_CORETYPE" not in os.environ
    with portable_workers(enabled=False):
        env, _ = _spawned()
    assert env["NPY_DISABLE_CPU_FEATURES"] is None


def test_a_worker_whose_libraries_are_not_pinned_refuses_to_generate(monkeypatch):
    monkeypatch.setattr(generate_module, "unpinned", lambda: ["numpy", "torch (AVX512)"])
    cfg = GenerateConfig(**CFG, workers=2)
    with pytest.raises(RuntimeError, match=rf"worker 1 runs numpy and torch \(AVX512\) .*{LEVEL}"):
        generate_module._worker_env(cfg, 1, 1)
    generate_module._worker_env(GenerateConfig(**CFG, workers=2, portable=False), 1, 1).close()


def test_the_manifest_records_the_arithmetic_that_made_the_data(tmp_path):
    pinned = generate(GenerateConfig(**CFG, workers=1), tmp_path / "pinned", progress=False)
    assert pinned.arithmetic["pinned"] == (LEVEL if PINNABLE else None)
    own = generate(
        GenerateConfig(**CFG, workers=1, portable=False), tmp_path / "own", progress=False
    )
    assert own.arithmetic["pinned"] is None
    assert own.arithmetic["cpu"] == pinned.arithmetic["cpu"] == arithmetic(True)["cpu"]
    assert own.generator == pinned.generator  # the same settings: how is not what


def test_a_cpu_below_the_pinned_level_is_left_to_its_own_kernels(monkeypatch):
    # told to run AVX2 kernels, its libraries would stop on an illegal instruction
    monkeypatch.setattr(portable, "_pinnable", lambda: False)
    monkeypatch.delenv("ATEN_CPU_CAPABILITY", raising=False)
    with portable_workers():
        assert "ATEN_CPU_CAPABILITY" not in os.environ
    assert arithmetic(True)["pinned"] is None
