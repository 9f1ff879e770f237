"""What every command line of the package shares: preset overrides written ``section.field=value``, and a
dataclass of run settings as options (one per field, its one-line doc as help)."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
from collections.abc import Callable
from typing import TypeVar

from semantic_exploration.config import Preset, field_docs, get_preset, with_overrides

ArgsT = TypeVar("ArgsT")


def parse_override(text: str) -> tuple[str, object]:
    """``section.field=value`` -> (key, value): the value as JSON where it is JSON (numbers, true / false,
    [lists]), a comma-separated list as a list, anything else as the string; ``with_overrides`` then gives it
    the field's type. ValueError if it is not an assignment."""
    key, separator, value = text.partition("=")
    key, value = key.strip(), value.strip()
    if not separator or not key:
        raise ValueError(f"an override is section.field=value, not {text!r}")
    with contextlib.suppress(json.JSONDecodeError):
        return key, json.loads(value)
    return key, ([part.strip() for part in value.split(",")] if "," in value else value)


def preset_with_overrides(name: str, overrides: list[str]) -> Preset:
    """Preset ``name`` with ``section.field=value`` overrides (see :func:`parse_override`)."""
    return with_overrides(get_preset(name), dict(parse_override(item) for item in overrides))


def check_at_least(args: object, minimum: float, *names: str) -> None:
    """ValueError naming the first of the options ``names`` (fields of ``args``) that is below ``minimum`` (or
    NaN); an option left unset (None) passes."""
    for name in names:
        if (value := getattr(args, name)) is not None and not value >= minimum:
            raise ValueError(f"--{name.replace('_', '-')} must be at least {minimum:g}, got {value:g}")


def parse_dataclass_args(
    config: type[ArgsT],
    argv: list[str] | None,
    prog: str,
    description: str,
    check: Callable[[ArgsT], None] | None = None,
) -> ArgsT:
    """An instance of the dataclass ``config`` from the command line: one option per field, its doc as help.
    ``check`` raises ValueError for settings no run can start with; that becomes a usage error (exit 2), before
    anything is built or written."""
    docs = field_docs(config)
    parser = argparse.ArgumentParser(prog=prog, description=description)
    for spec in dataclasses.fields(config):  # type: ignore[arg-type]
        option = "--" + spec.name.replace("_", "-")
        default = spec.default_factory() if spec.default_factory is not dataclasses.MISSING else spec.default
        if isinstance(default, bool):
            parser.add_argument(option, action=argparse.BooleanOptionalAction, default=default, help=docs[spec.name])
        elif isinstance(default, list):
            parser.add_argument(option, nargs="*", default=default, help=docs[spec.name])
        else:
            parser.add_argument(option, type=type(default), default=default, help=docs[spec.name])
    args = config(**vars(parser.parse_args(argv)))
    if check is not None:
        try:
            check(args)
        except ValueError as error:
            parser.error(str(error))
    return args
