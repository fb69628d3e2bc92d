"""Real constructor signatures and srl's own members only, in the API reference.

Why autodoc needs help: it reads a class's signature from, in this order, a metaclass
``__call__``, the class's ``__new__`` and only then ``__init__``. TorchRL and tensordict
define the first two: ``EnvBase``'s metaclass (``_EnvPostInit``), ``Sampler``'s
(``_SamplerMeta``) and the datasets' (``_RayServiceMetaClass``) define ``__call__(cls,
*args, **kwargs)``,
and ``TensorDictModuleBase`` (so every ``LossModule``) defines ``__new__(cls, *args,
**kwargs)``. Each is a pass-through to ``__init__``, yet autodoc stops at the first one
and prints ``(*args, **kwargs)``. :func:`constructor_signature` reads ``__init__``
instead, which is what a user calls.

Members: only what srl's classes define is documented (autodoc's default, without
``:inherited-members:``), and ``autodoc_inherit_docstrings = False`` (in ``conf.py``) stops
an override without a docstring (``forward``, ``train``, ``register``) from showing
PyTorch's or TorchRL's text; :func:`skip_member` drops TorchRL's plumbing.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
from typing import Any

from sphinx.util import inspect as sphinx_inspect

#: Class attributes TorchRL reads, not part of srl's API: ``default_keys`` aliases the
#: loss's ``_AcceptedKeys`` (its keys are in the class docstring).
PLUMBING = frozenset({"default_keys"})


def _init_owner(cls: type) -> type | None:
    """The class in ``cls``'s MRO whose ``__init__`` a call to ``cls`` runs."""
    return next((k for k in cls.__mro__ if "__init__" in vars(k)), None)


def constructor_signature(cls: type) -> inspect.Signature | None:
    """The signature ``cls(...)`` accepts, from ``__init__`` past the pass-through wrappers.

    ``None`` leaves the class to autodoc: one whose ``__init__`` comes from outside srl
    (an exception, a ``NamedTuple``), except ``torch.nn.Module.__init__``, whose
    ``(*args, **kwargs)`` accepts nothing: an srl module without an ``__init__`` of its
    own is built with no argument, so it gets ``()``.
    """
    import torch

    owner = _init_owner(cls)
    if owner is torch.nn.Module:
        return inspect.Signature()
    if owner is None or not owner.__module__.startswith("srl"):
        return None
    sig = sphinx_inspect.signature(vars(owner)["__init__"], bound_method=True)
    return _factory_defaults(cls, sig) if dataclasses.is_dataclass(cls) else sig


class _Default:
    """A default whose ``repr`` is given: a dataclass field's factory value."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return self.text


def _factory_text(factory: Any) -> str:
    """What a ``default_factory`` makes, as a Python expression (``...`` if not one)."""
    try:
        text = repr(factory())
        ast.parse(text, mode="eval")
    except Exception:  # a factory that needs context, or a repr that is no expression
        return "..."
    return text


def _factory_defaults(cls: type, sig: inspect.Signature) -> inspect.Signature:
    """``field(default_factory=list)`` shows as ``= []``, not as ``= <factory>``.

    ``<factory>`` is no Python expression, so Sphinx cannot parse such a signature and
    prints it as raw text, with its type hints unlinked.
    """
    factories = {
        f.name: f.default_factory
        for f in dataclasses.fields(cls)
        if f.default_factory is not dataclasses.MISSING
    }
    params = [
        p.replace(default=_Default(_factory_text(factories[p.name]))) if p.name in factories else p
        for p in sig.parameters.values()
    ]
    return sig.replace(parameters=params)


def process_signature(
    app: Any, what: str, name: str, obj: Any, options: Any, signature: str | None, ret: str | None
) -> tuple[str, str | None] | None:
    """``autodoc-process-signature``: an srl class's signature from its ``__init__``."""
    if what != "class" or not getattr(obj, "__module__", "").startswith("srl"):
        return None
    sig = constructor_signature(obj)
    if sig is None:
        return None
    config = app.config
    text = sphinx_inspect.stringify_signature(
        sig,
        show_annotation=config.autodoc_typehints not in ("none", "description"),
        show_return_annotation=False,
        unqualified_typehints=config.autodoc_typehints_format == "short",
    )
    return text, ret


def process_bases(app: Any, name: str, obj: Any, options: Any, bases: list[type]) -> None:
    """``autodoc-process-bases``: no "Bases: object" under every dataclass."""
    bases[:] = [base for base in bases if base is not object]


def skip_member(app: Any, what: str, name: str, obj: Any, skip: bool, options: Any) -> bool | None:
    """``autodoc-skip-member``: hide TorchRL's plumbing attributes."""
    if what == "class" and name in PLUMBING:
        return True
    return None


def _import(name: str) -> Any:
    module, _, attr = name.rpartition(".")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError):
        return None


def resolve_defining_path(app: Any, env: Any, node: Any, contnode: Any) -> Any:
    """``missing-reference``: ``srl.nets.actor.make_actor`` links to ``srl.nets.make_actor``.

    Signatures and docstrings name srl's functions by their defining module; the API
    page documents them where their package exports them. (Classes need no help:
    autodoc records their defining path as a canonical name.)
    """
    target = node.get("reftarget", "")
    if node.get("refdomain") != "py" or not target.startswith("srl."):
        return None
    domain = env.get_domain("py")
    parts = target.split(".")
    for cut in range(len(parts) - 2, 1, -1):
        exported = ".".join([*parts[:cut], parts[-1]])
        if exported in domain.objects and _import(exported) is _import(target) is not None:
            return domain.resolve_xref(
                env, node["refdoc"], app.builder, node["reftype"], exported, node, contnode
            )
    return None


def setup(app: Any) -> dict[str, Any]:
    app.connect("autodoc-process-signature", process_signature)
    app.connect("autodoc-process-bases", process_bases)
    app.connect("autodoc-skip-member", skip_member)
    app.connect("missing-reference", resolve_defining_path)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
