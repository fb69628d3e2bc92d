"""Generates the configuration reference from the config dataclasses, at build time.

``{srl-config-reference}`` in ``docs/config_reference.md`` expands to one section per
config node: its schema's docstring, a table of every field (type, default, description
from the ``Attributes:`` section, a trailing comment in the class, or a comment in the
group's YAML files) and the group's options with what each sets. Nothing is copied by
hand, so the page cannot drift from the code; ``tests/test_docs.py`` checks it lists
every field of every schema.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import re
import typing
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CONF = ROOT / "conf"

_ENTRY = re.compile(r"^(?P<names>\w+(?:\s*,\s*\w+)*)\s*:\s*(?P<text>.*)$")
_NOQA = re.compile(r"noqa(?::\s*[A-Z0-9, ]+)?(?:\s*\([^)]*\))?")


def schemas() -> list[tuple[str, type]]:
    """Every config node with a schema, as ``(key in the composed config, dataclass)``.

    The Hydra groups come from :data:`srl.config.SCHEMAS` (what Hydra validates); the
    other nodes are those whose dataclass a console script builds from the node.
    """
    from srl.config import SCHEMAS
    from srl.data.behaviour import BehaviourConfig
    from srl.trainers.offline import TrainConfig

    nodes = dict(SCHEMAS)
    nodes.update({"train": TrainConfig, "behaviour": BehaviourConfig})
    return list(nodes.items())


def _docstring_parts(cls: type) -> tuple[str, dict[str, str]]:
    """The docstring's text before its sections, and its ``Attributes:`` entries."""
    doc = inspect.getdoc(cls) or ""
    if doc.startswith(cls.__name__ + "("):  # dataclass's generated signature: no docstring
        return "", {}
    lines = doc.splitlines()
    intro: list[str] = []
    entries: dict[str, list[str]] = {}
    i = 0
    while i < len(lines) and not re.match(r"^[A-Z]\w*:\s*$", lines[i]):
        intro.append(lines[i])
        i += 1
    current: list[str] = []
    in_attributes = False
    for line in lines[i:]:
        if re.match(r"^[A-Z]\w*:\s*$", line):
            in_attributes = line.strip() == "Attributes:"
            current = []
            continue
        if not in_attributes or not line.strip():
            continue
        indent = len(line) - len(line.lstrip())
        match = _ENTRY.match(line.strip())
        if indent <= 4 and match:
            current = [match["text"].strip()]
            for name in re.split(r"\s*,\s*", match["names"]):
                entries[name] = current  # names sharing one entry share its text
        else:  # a continuation line of the current entry
            current.append(line.strip())
    text = {name: " ".join(parts) for name, parts in entries.items()}
    return _myst("\n".join(intro).strip()), {k: _myst(v) for k, v in text.items()}


def _myst(text: str) -> str:
    """reST inline markup of a docstring as MyST: ``:role:`x``` -> ``{role}`x```."""
    return re.sub(r":(\w+):`", r"{\1}`", text)


def _source_comments(cls: type) -> dict[str, str]:
    """``field: type = default  # comment`` lines of the class body and its bases' (a class
    made at run time, without source, has none)."""
    comments = {}
    for owner in reversed([c for c in cls.__mro__ if dataclasses.is_dataclass(c)]):
        try:
            source = inspect.getsource(owner)
        except (OSError, TypeError):
            continue
        for line in source.splitlines():
            match = re.match(r"^\s+(\w+)\s*:[^#]*#\s*(.*)$", line)
            if match:
                text = _NOQA.sub("", match[2]).strip()
                if text:
                    comments[match[1]] = text
    return comments


def _variants(key: str, cls: type) -> dict[type, list[str]]:
    """The schemas of ``key``'s options, each with the options it validates: ``cls`` alone,
    or where the group's options have their own (``cls.schema_for``, e.g. ``agent``) each."""
    from omegaconf import OmegaConf

    if not hasattr(cls, "schema_for"):
        return {cls: []}
    variants: dict[type, list[str]] = {}
    for path in sorted((CONF / key).glob("*.yaml")):
        variants.setdefault(cls.schema_for(OmegaConf.load(path)), []).append(path.stem)
    return variants


def _flat(values: dict, prefix: str = "") -> dict:
    """A nested mapping's leaves by dotted name."""
    out = {}
    for name, value in values.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{name}."))
        else:
            out[f"{prefix}{name}"] = value
    return out


def _field_rows(key: str, cls: type, attributes: dict, comments: dict) -> list[tuple[str, str]]:
    """``(name, row)`` of every field of ``cls`` under ``key``; a nested schema's own
    fields follow its row."""
    hints = typing.get_type_hints(cls)
    rows = []
    for field in dataclasses.fields(cls):
        name, hint = f"{key}.{field.name}", hints[field.name]
        if dataclasses.is_dataclass(hint):
            intro, nested = _docstring_parts(hint)
            text = attributes.get(field.name) or intro.split("\n\n")[0]
            rows.append(
                (name, f"| `{name}` | {_cell(_type_name(hint))} | (a node) | {_cell(text)} |")
            )
            rows += _field_rows(name, hint, nested, _source_comments(hint))
            continue
        text = attributes.get(field.name) or comments.get(field.name) or ""
        rows.append((name, f"| `{name}` | {_cell(_type_name(hint))} | "
                           f"{_cell(_value(_default(field)))} | {_cell(text)} |"))  # fmt: skip
    return rows


def _yaml_comments(group: str) -> dict[str, str]:
    """``key: value  # comment`` lines of the group's YAML files (first file wins)."""
    comments: dict[str, str] = {}
    for path in sorted((CONF / group).glob("*.yaml")):
        for line in path.read_text().splitlines():
            match = re.match(r"^(\w+):[^#]*#\s*(.*)$", line)
            if match:
                comments.setdefault(match[1], match[2].strip())
    return comments


def _type_name(tp) -> str:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Union and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return " or ".join(_type_name(a) for a in rest) + " or null"
    if origin is typing.Literal:
        return " \\| ".join(repr(a) for a in args)
    if origin is not None:
        return f"{getattr(origin, '__name__', str(origin))}[{', '.join(map(_type_name, args))}]"
    return getattr(tp, "__name__", str(tp))


def _default(field: dataclasses.Field):
    if field.default is not dataclasses.MISSING:
        return field.default
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return dataclasses.MISSING


def _value(value) -> str:
    if value is dataclasses.MISSING:
        return "(required)"
    if value is None:
        return "`null`"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, str):
        return f'`"{value}"`' if value == "" else f"`{value}`"
    if isinstance(value, tuple):
        value = list(value)
    return f"`{value}`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _yaml_header(path: Path) -> str:
    """The comment block at the top of a YAML file, as one paragraph."""
    lines = []
    for line in path.read_text().splitlines():
        text = line.lstrip("#").strip()
        if text.startswith("@package"):
            continue
        command = line.startswith("#   ")  # an indented example command ends the paragraph
        if not line.startswith("#") or command or (not text and lines):
            break
        lines.append(text)
    header = " ".join(lines)
    return header[:-1] + "." if header.endswith(":") else header


def _options(key: str, cls: type) -> list[str]:
    """The group's option files and the fields each sets away from the schema's default."""
    from omegaconf import OmegaConf

    folder = CONF / key
    if not folder.is_dir():
        return []
    out = ["", f"Options (`conf/{key}/`; pick one with `{key}=NAME`):", "",
           "| option | what it is | sets |", "| --- | --- | --- |"]  # fmt: skip
    for path in sorted(folder.glob("*.yaml")):
        values = OmegaConf.to_container(OmegaConf.load(path))
        values.pop("defaults", None)
        schema = cls.schema_for(values) if hasattr(cls, "schema_for") else cls
        defaults = _flat(OmegaConf.to_container(OmegaConf.structured(schema)))
        changed = []
        for name, value in _flat(values).items():
            default = defaults.get(name, dataclasses.MISSING)
            if isinstance(default, tuple):
                default = list(default)
            if value != default:
                changed.append(f"`{name}={value}`".replace("None", "null"))
        out.append(f"| `{path.stem}` | {_cell(_yaml_header(path))} | {_cell(', '.join(changed))} |")
    return out


def schema_section(key: str, cls: type) -> list[str]:
    """One node's section: intro, field table, and the group's options."""
    intro, attributes = _docstring_parts(cls)
    for name in re.findall(r"\{class\}`~?([\w.]+)`", intro):  # fields another class documents
        module, _, attr = name.rpartition(".")
        if not module:  # a bare name: MyST resolves it, there is no module to read here
            continue
        other = getattr(importlib.import_module(module), attr, None)
        if dataclasses.is_dataclass(other):
            attributes = {**_docstring_parts(other)[1], **attributes}
    variants = _variants(key, cls)
    out = [f"## `{key}`", "", f"Schema: `{cls.__module__}.{cls.__qualname__}`", ""]
    if len(variants) > 1:  # each option's own schema
        out[-2] += "; each option's: " + ", ".join(
            f"`{v.__qualname__}` ({', '.join(names)})" for v, names in variants.items()
        )
    out[-2] += "."
    if intro:
        out += [intro, ""]
    out += ["| field | type | default | description |", "| --- | --- | --- | --- |"]
    every = sum(variants.values(), [])
    rows: dict[tuple[str, str], tuple[str, list[str]]] = {}
    for variant, names in [(cls, every), *variants.items()]:
        docs = {**_docstring_parts(variant)[1], **attributes}
        comments = {**_yaml_comments(key), **_source_comments(variant)}
        for name, row in _field_rows(key, variant, docs, comments):
            node = row.split(" | ")[1] if "| (a node) |" in row else ""  # a node's type: a row each
            seen = rows.setdefault((name, node), (row, []))[1]
            seen.extend(n for n in names if n not in seen)
    for row, names in rows.values():  # a field only some options have says which
        out.append(row if sorted(names) == sorted(every) else f"{row[:-2]} ({', '.join(names)}) |")
    out += _options(key, cls)
    return out + [""]


def top_level_section() -> list[str]:
    """Keys of ``conf/config.yaml`` that are not schema nodes: shared values and paths."""
    from omegaconf import OmegaConf

    config = CONF / "config.yaml"
    tree = OmegaConf.to_container(OmegaConf.load(config), resolve=False)
    with_schema = {key for key, _ in schemas()}
    comments: dict[str, str] = {}
    parent, above = None, []
    for line in config.read_text().splitlines():
        match = re.match(r"^(\s*)(\w+):[^#]*(?:#\s*(.*))?$", line)
        if line.startswith("#"):
            above.append(line.lstrip("#").strip())
            continue
        if not match:
            above = []
            continue
        if not match[1] and above:  # a comment block right above a top-level key
            comments[match[2]] = " ".join(above)
        above = []
        name = match[2] if not match[1] else f"{parent}.{match[2]}"
        if not match[1]:
            parent = match[2]
        if match[3]:
            comments[name] = match[3].strip()
    rows = []
    for key, value in tree.items():
        if key in with_schema or key in ("defaults", "hydra"):
            continue
        if not isinstance(value, dict):
            rows.append(f"| `{key}` | {_cell(_value(value))} | {_cell(comments.get(key, ''))} |")
            continue
        rows.append(f"| `{key}` | (a node) | {_cell(comments.get(key, ''))} |")
        for sub, v in value.items():
            name = f"{key}.{sub}"
            rows.append(f"| `{name}` | {_cell(_value(v))} | {_cell(comments.get(name, ''))} |")
    return ["## Other keys of `conf/config.yaml`", "",
            "Values every stage shares, and nodes read as plain mappings (no schema).", "",
            "| key | default | description |", "| --- | --- | --- |", *rows, ""]  # fmt: skip


def other_groups_section() -> list[str]:
    """Option folders of ``conf/`` without a schema: experiments and Hydra launchers."""
    with_schema = {key for key, _ in schemas()}
    folders = sorted({p.parent for p in CONF.glob("**/*.yaml") if p.parent != CONF})
    out = ["## Experiments and launchers", "",
           "Groups without a schema of their own: an `experiment` pins the overrides of a "
           "paper figure (its values go through the schemas above); a `hydra/launcher` "
           "decides where a multirun's jobs run.", ""]  # fmt: skip
    for folder in folders:
        group = folder.relative_to(CONF).as_posix()
        if group in with_schema:
            continue
        out += [f"`{group}` (`conf/{group}/`, pick one with `{group}=NAME`):", "",
                "| option | what it is |", "| --- | --- |"]  # fmt: skip
        for path in sorted(folder.glob("*.yaml")):
            out.append(f"| `{path.stem}` | {_cell(_yaml_header(path))} |")
        out.append("")
    return out


def render() -> str:
    """The whole reference, as MyST markdown."""
    lines: list[str] = []
    for key, cls in schemas():
        lines += schema_section(key, cls)
    lines += other_groups_section()
    lines += top_level_section()
    return "\n".join(lines)


def setup(app):
    from docutils import nodes
    from docutils.statemachine import StringList
    from sphinx.util.docutils import SphinxDirective

    class ConfigReference(SphinxDirective):
        """Expands to :func:`render`'s markdown."""

        def run(self):
            for path in [*CONF.glob("*.yaml"), *CONF.glob("*/*.yaml")]:
                self.env.note_dependency(str(path))
            for _, cls in schemas():
                self.env.note_dependency(inspect.getsourcefile(cls))
            container = nodes.section()
            self.state.nested_parse(StringList(render().splitlines()), 0, container,
                                    match_titles=True)  # fmt: skip
            return container.children

    app.add_directive("srl-config-reference", ConfigReference)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
