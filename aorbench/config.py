"""Frozen-dataclass configs: strict overrides, type checks and JSON round-trips.

Configs across aorbench are frozen dataclasses whose defaults are the papers' values. This module
is the one place that turns outside input (a CLI ``key=value``, a stored ``config.json``) into a
config: unknown fields, wrong types and out-of-range values become a :class:`ConfigError` naming
the field. Values are parsed as JSON literals, never evaluated.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from typing import Any, Literal, TypeVar, Union, get_args, get_origin

from aorbench.errors import ConfigError

ConfigT = TypeVar("ConfigT")


OMIT_AT_DEFAULT = "omit_at_default"
"""Field metadata key: :func:`config_to_dict` leaves the field out while it holds its default."""


def added_field(default: Any) -> Any:
    """A config field added after results were stored under the config without it.

    :func:`config_to_dict` leaves it out while it holds ``default``, so every stored configuration
    that the field does not change keeps its dict (and a stored run stays comparable with the grid
    that reuses it); a non-default value is written as usual, and loading fills the default in.
    ``default`` must be immutable (a str, number, bool, None or tuple)."""
    return dataclasses.field(default=default, metadata={OMIT_AT_DEFAULT: True})


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            item.name: _plain(getattr(value, item.name))
            for item in dataclasses.fields(value)
            if not (item.metadata.get(OMIT_AT_DEFAULT) and getattr(value, item.name) == item.default)
        }
    if isinstance(value, (list, tuple)):
        return [_plain(element) for element in value]
    if isinstance(value, dict):
        return {key: _plain(element) for key, element in value.items()}
    return value


def config_to_dict(config: Any) -> dict[str, Any]:
    """The config as a JSON-able dict (tuples become lists, nested configs become dicts); fields
    made with :func:`added_field` are left out while they hold their default."""
    if not dataclasses.is_dataclass(config):
        raise TypeError(f"{config!r} is not a dataclass instance")
    return json.loads(json.dumps(_plain(config)))


def _coerce(name: str, value: Any, annotation: Any) -> Any:
    """Check ``value`` against ``annotation`` and return it in the annotated form."""
    origin = get_origin(annotation)
    if annotation is Any:
        return value
    if origin is Literal:
        allowed = get_args(annotation)
        if value not in allowed:
            raise ConfigError(f"{name}: {value!r} is not one of {', '.join(map(repr, allowed))}")
        return value
    if origin in (Union, types.UnionType):
        options = get_args(annotation)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _coerce(name, value, option)
            except ConfigError as error:
                errors.append(str(error))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{name}: {value!r} fits none of {annotation}")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{name}: expected a list, got {value!r}")
        args = get_args(annotation)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(name, item, args[0]) for item in value)
        if len(args) != len(value):
            raise ConfigError(f"{name}: expected {len(args)} items, got {len(value)}")
        return tuple(_coerce(name, item, arg) for item, arg in zip(value, args, strict=True))
    if dataclasses.is_dataclass(annotation):
        if isinstance(value, annotation):
            return value
        if isinstance(value, dict):
            return config_from_dict(annotation, value)
        raise ConfigError(f"{name}: expected a mapping for {annotation.__name__}, got {value!r}")
    if annotation is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{name}: expected true or false, got {value!r}")
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
            raise ConfigError(f"{name}: expected an integer, got {value!r}")
        return int(value)
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{name}: expected a number, got {value!r}")
        return float(value)
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: expected a string, got {value!r}")
        return value
    raise TypeError(f"config field {name} has an annotation this loader does not handle: {annotation}")


def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def replace_checked(config: ConfigT, overrides: dict[str, Any]) -> ConfigT:
    """``dataclasses.replace`` with every override name and type checked.

    The dataclass's own ``__post_init__`` then checks ranges; a ValueError it raises is reported
    as a ConfigError naming the config.
    """
    cls = type(config)
    hints = _field_types(cls)
    names = {field.name for field in dataclasses.fields(cls) if field.init}
    checked = {}
    for key, value in overrides.items():
        if key not in names:
            raise ConfigError(
                f"{cls.__name__} has no field {key!r} (fields: {', '.join(sorted(names))})"
            )
        checked[key] = _coerce(f"{cls.__name__}.{key}", value, hints[key])
    try:
        return dataclasses.replace(config, **checked)
    except ValueError as error:
        raise ConfigError(f"{cls.__name__}: {error}") from None


def config_from_dict(cls: type[ConfigT], values: dict[str, Any]) -> ConfigT:
    """Build ``cls`` from a stored dict, every field checked as an override of the defaults."""
    try:
        default = cls()
    except TypeError:
        raise TypeError(f"{cls.__name__} needs defaults for every field to be loaded from a dict") from None
    return replace_checked(default, values)


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """Parse CLI ``key=value`` items; values are JSON literals, else plain strings."""
    parsed: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"override {item!r} is not of the form key=value")
        try:
            parsed[key] = json.loads(raw)
        except json.JSONDecodeError:
            parsed[key] = raw
    return parsed
