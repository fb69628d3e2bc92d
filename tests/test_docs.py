"""The Sphinx docs build without a warning, and the configuration reference is complete."""

from __future__ import annotations

import dataclasses
import html as html_lib
import importlib
import importlib.util
import inspect
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from omegaconf import OmegaConf
from torch.nn import Module

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

sys.path.insert(0, str(DOCS / "_ext"))
import config_reference  # noqa: E402

#: A pass-through signature: what autodoc showed for TorchRL-based classes.
PASSTHROUGH = re.compile(r"\*args\b.*\*\*kwargs")

needs_sphinx = pytest.mark.skipif(
    not all(importlib.util.find_spec(m) for m in ("sphinx", "myst_parser", "sphinx_rtd_theme")),
    reason="sphinx, myst-parser and sphinx-rtd-theme come with the dev extra",
)


@pytest.fixture(scope="module")
def html(tmp_path_factory):
    """One warning-free HTML build (``-W``: a warning fails it), shared by the tests."""
    out = tmp_path_factory.mktemp("html")
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
         str(DOCS), str(out)],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )  # fmt: skip
    warnings = [line for line in proc.stderr.splitlines() if "WARNING" in line or "ERROR" in line]
    assert proc.returncode == 0 and not warnings, "\n".join(warnings) or proc.stderr[-3000:]
    return out


def test_reference_lists_every_field_of_every_schema():
    page = config_reference.render()
    assert {key for key, _ in config_reference.schemas()} >= {
        "task", "obs", "scale", "generate", "agent", "reward", "supervision", "train", "behaviour",
    }  # fmt: skip
    for key, cls in config_reference.schemas():
        assert f"## `{key}`" in page
        for field in dataclasses.fields(cls):
            assert f"| `{key}.{field.name}` |" in page, f"{key}.{field.name} missing"


def test_reference_lists_every_top_level_key_and_group_option():
    page = config_reference.render()
    tree = OmegaConf.to_container(OmegaConf.load(ROOT / "conf" / "config.yaml"), resolve=False)
    for key in set(tree) - {"defaults", "hydra"}:
        assert f"`{key}" in page, key
    for key, _ in config_reference.schemas():
        for option in (ROOT / "conf" / key).glob("*.yaml"):
            assert f"| `{option.stem}` |" in page, f"{key}={option.stem} missing"


def test_reference_reads_defaults_and_descriptions():
    page = config_reference.render()
    assert "| `reward.t0` | int or null | `150` | tgr, tgr_i: the shared time (eq. 3)" in page
    assert "| `scale.episodes` | int | `1000` | dataset size |" in page  # a trailing comment
    assert "| `supervision.probability` | float or null | `null` |" in page
    assert "`episodes=6`" in page  # what scale=tiny sets


@needs_sphinx
def test_docs_build_without_warnings(html):
    for page in ("index", "quickstart", "concepts", "examples", "dataset_format", "relabel_guide",
                 "config_reference", "api"):  # fmt: skip
        assert (html / f"{page}.html").is_file(), page
    reference = (html / "config_reference.html").read_text()
    for key, cls in config_reference.schemas():
        for field in dataclasses.fields(cls):
            assert f"{key}.{field.name}<" in reference, f"{key}.{field.name} not rendered"
    assert "CRRLoss" in (html / "api.html").read_text()
    assert "\\mathbb{E}" in (html / "concepts.html").read_text()  # the equations reach MathJax


def api_classes() -> list[tuple[str, type]]:
    """Every class the API page documents: the ``__all__`` of each module it automodules."""
    modules = re.findall(r"^\.\. automodule:: (\S+)", (DOCS / "api.md").read_text(), re.M)
    assert modules, "docs/api.md documents no module"
    out = []
    for name in modules:
        module = importlib.import_module(name)
        for attr in module.__all__:
            obj = getattr(module, attr)
            if inspect.isclass(obj) and not issubclass(obj, BaseException):
                out.append((f"{name}.{attr}", obj))
    return out


def _signatures(page: str) -> dict[str, str]:
    """Object id -> its signature line as text, for every object on an HTML page."""
    out = {}
    for ident, sig in re.findall(
        r'<dt class="sig sig-object py" id="([^"]+)">(.*?)</dt>', page, re.S
    ):
        text = html_lib.unescape(re.sub(r"<[^>]+>", "", sig))
        out[ident] = re.sub(r"\s+", " ", text).replace("\uf0c1", "").strip()
    return out


def _defined_by(cls: type, member: str) -> bool:
    """Whether ``cls`` defines ``member`` itself: in its body, or in its ``Attributes:``.

    An attribute the docstring names counts only if no PyTorch or TorchRL base has it.
    """
    if member in vars(cls) or member in vars(cls).get("__annotations__", {}):
        return True
    upstream = any(member in vars(k) for k in cls.__mro__[1:] if not k.__module__.startswith("srl"))
    named = re.search(rf"^\s*{re.escape(member)}\b[^\n]*:", inspect.getdoc(cls) or "", re.M)
    return bool(named) and not upstream


@needs_sphinx
def test_signature_hook_reads_the_constructor_of_every_api_class():
    import srl_autodoc

    app = SimpleNamespace(
        config=SimpleNamespace(autodoc_typehints="signature", autodoc_typehints_format="short")
    )
    hooked = set()
    for name, cls in api_classes():
        shown = srl_autodoc.process_signature(app, "class", name, cls, None, None, None)
        # None: autodoc's own signature stands (a class whose __init__ srl does not define).
        text = shown[0] if shown else str(inspect.signature(cls))
        assert not PASSTHROUGH.search(text), f"{name}{text}"
        if shown:
            hooked.add(name)
            # nn.Module.__init__(*args, **kwargs) takes no argument: such a class shows ().
            init = inspect.signature(cls.__init__) if cls.__init__ is not Module.__init__ else None
            for param in list(init.parameters)[1:] if init else []:
                assert param in text, f"{name}: {param} missing from {text}"
            assert init or text == "()", f"{name}{text}"
    # The classes TorchRL's metaclasses and __new__ hid (docs/_ext/srl_autodoc.py).
    assert {"srl.objectives.CRRLoss", "srl.envs.JacoEnv", "srl.data.TrajectoryDataset",
            "srl.data.EpisodeSubsetSampler", "srl.envs.ExpertPolicy"} <= hooked  # fmt: skip


@needs_sphinx
def test_signature_hook_shows_a_factory_default_as_its_value():
    import srl_autodoc

    from srl.evaluation import EvalResult

    sig = srl_autodoc.constructor_signature(EvalResult)
    assert repr(sig.parameters["successes"].default) == "[]"  # was <factory>, no Python


@needs_sphinx
def test_api_page_shows_real_signatures_and_only_srls_members(html):
    page = (html / "api.html").read_text()
    sigs = _signatures(page)
    classes = {ident for ident, text in sigs.items() if text.startswith("class ")}
    assert len(classes) >= 30, sorted(classes)
    for ident in classes:
        assert not PASSTHROUGH.search(sigs[ident]), sigs[ident]
    assert "actor_network: ProbabilisticTensorDictSequential" in sigs["srl.objectives.CRRLoss"]
    assert "task: str = 'box'" in sigs["srl.envs.JacoEnv"]
    assert "path: str | Path" in sigs["srl.data.TrajectoryDataset"]
    members = [i for i in sigs if i.rpartition(".")[0] in classes]
    assert "srl.data.TrajectoryDataset.returns_to_go" in members
    for ident in members:
        owner, _, member = ident.rpartition(".")
        module, _, cls_name = owner.rpartition(".")
        cls = getattr(importlib.import_module(module), cls_name)
        assert _defined_by(cls, member), f"{ident} is inherited, not defined by {owner}"
    # Overrides without a docstring of their own no longer show nn.Module's or TorchRL's.
    assert "Define the computation performed at every call" not in page
    assert "Registers the hook in the trainer" not in page
    bases = [re.sub(r"<[^>]+>", "", b) for b in re.findall(r"<p>Bases: (.*?)</p>", page)]
    assert bases and "object" not in bases  # no "Bases: object" under each dataclass


@needs_sphinx
def test_api_page_links_to_pytorch_torchrl_and_tensordict(html):
    page = (html / "api.html").read_text()
    for url in (
        "https://docs.pytorch.org/rl/stable/reference/generated/torchrl.objectives.LossModule.html",
        "https://docs.pytorch.org/rl/stable/reference/generated/torchrl.envs.EnvBase.html",
        "https://docs.pytorch.org/tensordict/stable/reference/generated/"
        "tensordict.nn.ProbabilisticTensorDictSequential.html",
        "https://docs.pytorch.org/docs/stable/tensors.html#torch.Tensor",
        "https://docs.pytorch.org/docs/stable/generated/torch.nn.Module.html",
    ):
        assert f'href="{url}"' in page, url


@needs_sphinx
def test_inventories_resolve_documented_and_defining_names(tmp_path):
    import inventories
    from sphinx.util.inventory import InventoryFile

    paths = inventories.write_all(tmp_path)
    with paths["torchrl"].open("rb") as f:
        inv = InventoryFile.load(f, "https://rl/", lambda base, uri: base + uri)
    classes = inv.data["py:class"] if hasattr(inv, "data") else inv["py:class"]
    page = "https://rl/reference/generated/torchrl.objectives.LossModule.html"
    assert classes["torchrl.objectives.LossModule"].uri == page
    assert classes["torchrl.objectives.common.LossModule"].uri == page  # autodoc's path


@needs_sphinx
def test_an_upstream_name_without_an_inventory_entry_is_reported():
    import inventories

    assert inventories._known("torchrl.objectives.common.LossModule")
    assert inventories._known("tensordict._nestedkey.NestedKey")  # no upstream page: text
    assert not inventories._known("torch.nn.Linear")  # the build warns: -W fails it
    assert not inventories._known("torchrl.no_such_thing")
