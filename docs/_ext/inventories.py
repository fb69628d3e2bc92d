"""Offline intersphinx inventories for PyTorch, TorchRL and tensordict.

The docs build has no network (neither has CI), so intersphinx cannot fetch the
projects' ``objects.inv``. This extension writes small ones instead, at build time,
into ``<doctreedir>/inventories/`` (under ``docs/_build``, never committed): one entry for
each upstream object srl's docs reference, under the name its project documents it by
(``torchrl.objectives.LossModule``) and under the module path autodoc writes in
signatures and base lists (``torchrl.objectives.common.LossModule``), both pointing to
the object's page on the project's site. Every name is imported from the installed
package, so a rename upstream fails the build instead of leaving a dead link.

A reference to ``torch``, ``torchrl`` or ``tensordict`` that neither an entry nor
:data:`UNDOCUMENTED` covers is a build warning (so an error under ``-W``): add the
object to :data:`PROJECTS` (with its page) or, if its project has no page for it,
to :data:`UNDOCUMENTED`.

Run as a script to write the inventories somewhere to inspect them::

    python docs/_ext/inventories.py /tmp/inv
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import importlib
import inspect
import zlib
from pathlib import Path
from typing import Any

from sphinx.util import logging

LOGGER = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Project:
    """One upstream project: its site and the objects srl's docs link to.

    Attributes:
        title: the project's name in the inventory header.
        package: the importable package (its version goes in the header).
        url: the root of its stable docs.
        default_page: the page of a name without an explicit one, ``{name}`` filled in.
        objects: documented name -> page (relative to ``url``; ``None``: the default).
    """

    title: str
    package: str
    url: str
    default_page: str
    objects: dict[str, str | None]


def _torch_anchor(page: str) -> str:
    return page + "#{name}"


PROJECTS: dict[str, Project] = {
    "torch": Project(
        title="PyTorch",
        package="torch",
        url="https://docs.pytorch.org/docs/stable/",
        default_page="generated/{name}.html",
        objects={
            "torch.Tensor": _torch_anchor("tensors.html"),
            "torch.device": _torch_anchor("tensor_attributes.html"),
            "torch.dtype": _torch_anchor("tensor_attributes.html"),
            "torch.Size": _torch_anchor("size.html"),
            "torch.Generator": None,
            "torch.nn.Module": None,
            "torch.nn.Sequential": None,
            "torch.optim.Optimizer": _torch_anchor("optim.html"),
            "torch.optim.lr_scheduler.LRScheduler": None,
            # The distributions page anchors each class by its defining module.
            "torch.distributions.Distribution": "distributions.html#{module}",
            "torch.distributions.Independent": "distributions.html#{module}",
            "torch.distributions.Normal": "distributions.html#{module}",
            "torch.distributions.TransformedDistribution": "distributions.html#{module}",
        },
    ),
    "torchrl": Project(
        title="TorchRL",
        package="torchrl",
        url="https://docs.pytorch.org/rl/stable/",
        default_page="reference/generated/{name}.html",
        objects=dict.fromkeys(
            [
                "torchrl.envs.EnvBase",
                "torchrl.envs.transforms.Transform",
                "torchrl.data.Bounded",
                "torchrl.data.Composite",
                "torchrl.data.ReplayBuffer",
                "torchrl.data.TensorDictPrioritizedReplayBuffer",
                "torchrl.data.replay_buffers.Sampler",
                "torchrl.data.replay_buffers.TensorStorage",
                "torchrl.data.datasets.BaseDatasetExperienceReplay",
                "torchrl.modules.TanhNormal",
                "torchrl.modules.tensordict_module.ProbabilisticActor",
                "torchrl.objectives.LossModule",
                "torchrl.objectives.BCLoss",
                "torchrl.objectives.ValueEstimators",
                "torchrl.objectives.SoftUpdate",
                "torchrl.objectives.HardUpdate",
                "torchrl.trainers.Trainer",
                "torchrl.trainers.TrainerHookBase",
            ]
        ),
    ),
    "tensordict": Project(
        title="tensordict",
        package="tensordict",
        url="https://docs.pytorch.org/tensordict/stable/",
        default_page="reference/generated/{name}.html",
        objects=dict.fromkeys(
            [
                "tensordict.TensorDict",
                "tensordict.TensorDictBase",
                "tensordict.nn.TensorDictModule",
                "tensordict.nn.TensorDictModuleBase",
                "tensordict.nn.TensorDictSequential",
                "tensordict.nn.ProbabilisticTensorDictModule",
                "tensordict.nn.ProbabilisticTensorDictSequential",
                "tensordict.nn.InteractionType",
            ]
        ),
    ),
}

#: Referenced (in signatures or base lists) but without a page of their own upstream:
#: they stay plain text.
UNDOCUMENTED = frozenset(
    {
        "tensordict.NestedKey",
        "torchrl.objectives.utils.TargetNetUpdater",
        "torchrl.trainers.trainers.OptimizationStepper",
    }
)


def resolve(name: str) -> Any:
    """The object a dotted name imports to (the longest importable module, then attributes).

    Raises:
        ImportError: if nothing of ``name`` imports, or an attribute is missing.
    """
    parts = name.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            try:
                obj = getattr(obj, attr)
            except AttributeError as exc:
                raise ImportError(f"{name}: no attribute {attr!r}") from exc
        return obj
    raise ImportError(f"{name}: no importable module")


def _role(obj: Any) -> str:
    if inspect.ismodule(obj):
        return "py:module"
    if inspect.isclass(obj):
        return "py:exception" if issubclass(obj, BaseException) else "py:class"
    if inspect.isroutine(obj):
        return "py:function"
    return "py:data"


def _defined_name(obj: Any) -> str | None:
    """Where the object is defined (``module.qualname``): the path autodoc renders."""
    module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    return f"{module}.{qualname}" if module and qualname else None


def entries(project: Project) -> list[tuple[str, str, str]]:
    """``(name, role, page)`` for each object and each of its aliases, sorted by name."""
    out: dict[str, tuple[str, str]] = {}
    for name, page in project.objects.items():
        obj = resolve(name)
        defined = _defined_name(obj) or name
        uri = (page or project.default_page).format(name=name, module=defined)
        for alias in (name, defined):
            out.setdefault(alias, (_role(obj), uri))
    return sorted((name, role, uri) for name, (role, uri) in out.items())


def write_inventory(project: Project, path: Path) -> int:
    """Writes ``project``'s inventory (Sphinx's format, version 2); returns its entry count."""
    version = getattr(importlib.import_module(project.package), "__version__", "")
    header = (
        "# Sphinx inventory version 2\n"
        f"# Project: {project.title}\n"
        f"# Version: {version.split('+')[0]}\n"
        "# The remainder of this file is compressed using zlib.\n"
    )
    rows = entries(project)
    body = "".join(f"{name} {role} 1 {uri} -\n" for name, role, uri in rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(header.encode() + zlib.compress(body.encode()))
    return len(rows)


def write_all(directory: Path) -> dict[str, Path]:
    """Writes every project's inventory into ``directory``; returns key -> file."""
    paths = {key: directory / f"{key}.inv" for key in PROJECTS}
    for key, path in paths.items():
        write_inventory(PROJECTS[key], path)
    return paths


@functools.cache
def _covered() -> frozenset[int]:
    """The ids of the objects an inventory or :data:`UNDOCUMENTED` covers."""
    names = [name for project in PROJECTS.values() for name in project.objects]
    return frozenset(id(resolve(name)) for name in names + sorted(UNDOCUMENTED))


def _known(target: str) -> bool:
    """Whether ``target`` names an object some inventory or :data:`UNDOCUMENTED` covers."""
    if target in UNDOCUMENTED:
        return True
    try:
        return id(resolve(target)) in _covered()
    except ImportError:
        return False


def _set_mapping(app: Any, config: Any) -> None:
    """``config-inited``: writes the inventories and points intersphinx at them."""
    paths = write_all(Path(app.doctreedir) / "inventories")
    config.intersphinx_mapping = {
        key: (PROJECTS[key].url, str(path)) for key, path in paths.items()
    } | dict(config.intersphinx_mapping or {})


def _check_reference(app: Any, env: Any, node: Any, contnode: Any) -> None:
    """``missing-reference``: warns of an upstream name that no entry covers.

    Sphinx runs every handler of the event (intersphinx's too) on every reference it
    cannot resolve itself, so this checks coverage on its own rather than waiting for
    intersphinx to fail.
    """
    target = node.get("reftarget", "")
    if node.get("refdomain") != "py" or target.split(".")[0] not in PROJECTS:
        return None
    if not _known(target):
        LOGGER.warning(
            "%s has no offline inventory entry: add its documented name to PROJECTS in "
            "docs/_ext/inventories.py (or to UNDOCUMENTED if its project has no page)",
            target,
            location=node,
            type="intersphinx",
        )
    return None


def setup(app: Any) -> dict[str, Any]:
    app.setup_extension("sphinx.ext.intersphinx")
    # Before intersphinx's own config-inited handler (priority 800) validates the mapping.
    app.connect("config-inited", _set_mapping, priority=100)
    app.connect("missing-reference", _check_reference, priority=900)
    return {"parallel_read_safe": True, "parallel_write_safe": True}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path, help="directory to write <project>.inv into")
    args = parser.parse_args()
    for key, path in write_all(args.out).items():
        print(f"{key}: {path} ({len(entries(PROJECTS[key]))} entries)")


if __name__ == "__main__":
    main()
