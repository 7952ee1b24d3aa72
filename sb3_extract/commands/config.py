"""Command-line options built from frozen dataclasses, with an optional YAML file of the same keys.

Every field of the dataclasses a command uses becomes a flag ``--field-name`` (booleans get ``--x/--no-x``;
``None`` is spelled ``none``; dict and list fields take YAML/JSON text such as ``'{checkpoint: r3m.pt}'``).
Values are resolved as: dataclass default < ``--config file.yaml`` < explicit flags. Unknown YAML keys raise.
A field whose type is itself a dataclass (``PretrainConfig.model``) is spelled flat: its fields are flags and YAML keys
at the top level (``--hidden-dim``, ``hidden_dim: 64``); YAML may also nest them under the field's name.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import types
import typing
from pathlib import Path
from typing import Any

import yaml

_MISSING = dataclasses.MISSING


@functools.cache
def _class_field_docs(klass: type) -> dict[str, str]:
    """Field docstrings of one dataclass (the string literal after each annotated field), read from its source once."""
    import ast
    import inspect
    import textwrap

    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
    except (OSError, TypeError, SyntaxError):
        return {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    docs = {}
    for node, following in zip(body[:-1], body[1:], strict=True):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(following, ast.Expr)
            and isinstance(following.value, ast.Constant)
            and isinstance(following.value.value, str)
        ):
            docs[node.target.id] = " ".join(following.value.value.split())
    return docs


def _field_help(cls: type, name: str) -> str:
    # field docstrings are not kept at run time; inherited fields carry theirs in a base class
    for klass in cls.__mro__:
        if dataclasses.is_dataclass(klass) and name in _class_field_docs(klass):
            return _class_field_docs(klass)[name]
    return ""


def _unwrap_optional(tp: Any) -> tuple[Any, bool]:
    args = typing.get_args(tp)
    origin = typing.get_origin(tp)
    if (origin is typing.Union or origin is types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return (rest[0] if len(rest) == 1 else Any), True
    return tp, False


def _parser_for(tp: Any, optional: bool, name: str):
    base = typing.get_origin(tp) or tp

    def parse(text: str) -> Any:
        if optional and text.lower() in ("none", "null"):
            return None
        if base is bool:
            lowered = text.lower()
            if lowered in ("1", "true", "yes", "on"):
                return True
            if lowered in ("0", "false", "no", "off"):
                return False
            raise argparse.ArgumentTypeError(f"--{name}: expected true/false, got {text!r}")
        if base in (int, float, str):
            try:
                return base(text)
            except ValueError as error:
                raise argparse.ArgumentTypeError(f"--{name}: {error}") from error
        try:
            return yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise argparse.ArgumentTypeError(f"--{name}: not valid YAML/JSON: {error}") from error

    return parse


def _nested_dataclasses(cls: type) -> dict[str, type]:
    """Fields of ``cls`` whose type is a dataclass: field name -> that dataclass."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls) if dataclasses.is_dataclass(hints[f.name])}


def add_dataclass_arguments(parser: argparse.ArgumentParser, cls: type, skip: tuple[str, ...] = ()) -> None:
    """Add one flag per field of the dataclass ``cls`` (default ``SUPPRESS``, so only explicit flags are seen); the
    fields of a nested dataclass field get flags of their own, in a group of their own."""
    hints = typing.get_type_hints(cls)
    nested = _nested_dataclasses(cls)
    group = parser.add_argument_group(cls.__name__)
    for field in dataclasses.fields(cls):
        if field.name in skip:
            continue
        if field.name in nested:
            add_dataclass_arguments(parser, nested[field.name], skip)
            continue
        tp, optional = _unwrap_optional(hints[field.name])
        flag = "--" + field.name.replace("_", "-")
        help_text = _field_help(cls, field.name)
        default = field.default if field.default is not _MISSING else None
        if field.default is _MISSING and field.default_factory is not _MISSING:  # type: ignore[misc]
            default = field.default_factory()  # type: ignore[misc]
        if field.default is _MISSING and field.default_factory is _MISSING:  # type: ignore[misc]
            help_text = f"{help_text} (required, here or in --config)"
        else:
            help_text = f"{help_text} (default: {default!r})"
        if tp is bool and not optional:
            group.add_argument(
                flag, dest=field.name, action=argparse.BooleanOptionalAction, default=argparse.SUPPRESS, help=help_text
            )
        else:
            group.add_argument(
                flag,
                dest=field.name,
                type=_parser_for(tp, optional, flag[2:]),
                default=argparse.SUPPRESS,
                metavar=field.name.upper(),
                help=help_text,
            )


def load_yaml_config(path: str | Path | None) -> dict[str, Any]:
    """Read a YAML mapping of option names (``snake_case`` or ``kebab-case``) to values."""
    if path is None:
        return {}
    file = Path(path)
    if not file.is_file():
        raise FileNotFoundError(f"Config file {file} does not exist")
    try:
        data = yaml.safe_load(file.read_text()) or {}
    except yaml.YAMLError as error:
        raise ValueError(f"Config file {file} is not valid YAML: {error}") from error
    if not isinstance(data, dict):
        raise ValueError(f"Config file {file} must hold a mapping of option names to values, got {type(data).__name__}")
    return {str(key).replace("-", "_"): value for key, value in data.items()}


def _flat_names(cls: type) -> set[str]:
    """The option names of ``cls``: its fields, with a nested dataclass field's fields in place of that field."""
    nested = _nested_dataclasses(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.name not in nested}
    for sub in nested.values():
        names |= _flat_names(sub)
    return names


def _build(cls: type, given: dict[str, Any]) -> Any:
    """An instance of ``cls`` from flat option values (a nested dataclass field is built from its own fields)."""
    nested = _nested_dataclasses(cls)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name in nested:
            inner = {k: v for k, v in given.items() if k in _flat_names(nested[f.name])}
            if inner:
                values[f.name] = _build(nested[f.name], inner)
        elif f.name in given:
            values[f.name] = given[f.name]
    missing = [
        f.name
        for f in dataclasses.fields(cls)
        if f.name not in values and f.default is _MISSING and f.default_factory is _MISSING  # type: ignore[misc]
    ]
    if missing:
        raise ValueError(f"Missing required option(s) {', '.join('--' + m.replace('_', '-') for m in missing)}")
    try:
        return cls(**values)
    except TypeError as error:
        raise ValueError(f"Invalid options for {cls.__name__}: {error}") from error


def _flatten_nested_yaml(classes: list[type], yaml_values: dict[str, Any]) -> dict[str, Any]:
    """YAML values with a nested dataclass field's mapping (``model: {hidden_dim: 64}``) spread to the top level."""
    flat = dict(yaml_values)
    for cls in classes:
        for name, sub in _nested_dataclasses(cls).items():
            if name not in flat:
                continue
            inner = flat.pop(name)
            if not isinstance(inner, dict):
                raise ValueError(f"Config key {name!r} must be a mapping of {sub.__name__} fields, got {inner!r}")
            inner = {str(k).replace("-", "_"): v for k, v in inner.items()}
            unknown = sorted(set(inner) - _flat_names(sub))
            if unknown:
                raise ValueError(f"Unknown {name} keys {unknown}; valid keys are {sorted(_flat_names(sub))}")
            twice = sorted(set(inner) & set(flat))
            if twice:
                raise ValueError(f"Config keys {twice} are given both at the top level and under {name!r}")
            flat.update(inner)
    return flat


def resolve(args: argparse.Namespace, classes: list[type], yaml_values: dict[str, Any]) -> list[Any]:
    """Instances of ``classes`` from defaults, YAML values and explicit flags (in rising priority).

    :raises ValueError: on YAML keys that no class has, or on required fields given nowhere
    """
    yaml_values = _flatten_nested_yaml(classes, yaml_values)
    known: set[str] = set()
    for cls in classes:
        known |= _flat_names(cls)
    unknown = sorted(set(yaml_values) - known)
    if unknown:
        raise ValueError(f"Unknown config keys {unknown}; valid keys are {sorted(known)}")
    given = {**yaml_values, **{k: v for k, v in vars(args).items() if k in known}}
    return [_build(cls, {k: v for k, v in given.items() if k in _flat_names(cls)}) for cls in classes]
