"""Command-line pieces shared by ``launch.py`` and ``rant``: help with defaults, ``--version``,
and config errors that name the flag the user typed rather than the config key behind it.
"""

from __future__ import annotations

import argparse
import functools
from collections.abc import Sequence
from typing import Any

from rant.core.config import Config, ConfigError, default_dict, load_config

# (override text as given to load_config, what the user typed: "--robots 0", "--set k=v")
Labelled = Sequence[tuple[str, str]]


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's defaults formatter, quiet for flags whose default is 'not given'."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default in (None, False, [], argparse.SUPPRESS) or action.help is None:
            return action.help
        return super()._get_help_string(action)


class _Version(argparse.Action):
    """``--version``: the package version and the git commit (computed only when asked)."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS,
                 default: Any = argparse.SUPPRESS, help: str | None = None) -> None:
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        from rant.provenance import describe

        print(describe())
        parser.exit(0)


def add_version(p: argparse.ArgumentParser) -> None:
    """Add ``--version`` to ``p``."""
    p.add_argument("--version", action=_Version, help="print the rant version and git commit")


@functools.cache
def _defaults() -> dict[str, Any]:
    return default_dict()


def default(key: str) -> Any:
    """The shipped default of dotted config ``key`` (for help texts)."""
    node: Any = _defaults()
    for part in key.split("."):
        node = node[part]
    return node


def config_help(text: str, key: str, unit: str = "") -> str:
    """``text (key; default V unit)`` with V read from rant/core/default.toml."""
    value = default(key)
    shown = ("on" if value else "off") if isinstance(value, bool) else value
    shown = "generated" if shown == "" else f"{shown}{(' ' + unit) if unit else ''}"
    return f"{text} ({key}; default {shown})".replace("%", "%%")


def label_sets(sets: Sequence[str]) -> list[tuple[str, str]]:
    """``--set`` overrides labelled with what was typed."""
    return [(s, f"--set {s}") for s in sets]


def name_flags(message: str, labelled: Labelled) -> str:
    """``message`` of a :class:`ConfigError` with its source said as the flag typed.

    ``override 'run.robots=0': 'run.robots' must be ...`` becomes ``--robots 0: must be
    ...`` for a dedicated flag and ``--set run.robots=0: 'run.robots' must be ...`` for
    ``--set``, where the key is what the user wrote.
    """
    for text, label in labelled:
        source = f"override '{text}'"
        if source in message:
            out = message.replace(source, label)
            if not label.startswith("--set "):
                key = text.split("=", 1)[0].strip()
                out = out.replace(f"{label}: '{key}' ", f"{label}: ", 1)
            return out
    for text, label in labelled:  # range checks that do not say their source
        key = text.split("=", 1)[0].strip()
        if f"'{key}'" in message:
            return f"{label}: {message}"
    return message


def load_or_error(p: argparse.ArgumentParser, config: str | None, labelled: Labelled,
                  preset: str | None = None) -> Config:
    """Load the config; on an error exit 2 through ``p.error`` naming the flag typed."""
    try:
        return load_config(config, [t for t, _ in labelled], preset=preset)
    except ConfigError as exc:
        p.error(name_flags(str(exc), labelled))
