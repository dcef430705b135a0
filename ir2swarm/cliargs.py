"""Argparse types and a help formatter shared by every `ir2swarm` command and process entry point.

The types raise argparse.ArgumentTypeError, so argparse itself prints one line naming the flag
and exits 2 before any work starts. Output paths are checked without creating anything: the
command makes the folders only once every flag has parsed.
"""

from __future__ import annotations

import argparse
import math
import os
import re
from pathlib import Path


def _number(kind, text: str):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {'an integer' if kind is int else 'a number'}, got {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_int(text: str) -> int:
    value = _number(int, text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def non_negative_int(text: str) -> int:
    value = _number(int, text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def positive_float(text: str) -> float:
    value = _number(float, text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _nearest_existing(path: Path) -> Path:
    probe = path
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return probe


def check_output_file(path: str | Path) -> Path:
    """A file we may write at the end of a long run: not a folder, its folder exists or can be made."""
    p = Path(path)
    if str(path) == "":
        raise ValueError("empty path")
    if p.is_dir():
        raise ValueError(f"{p} is a directory")
    if p.exists():
        if not os.access(p, os.W_OK):
            raise ValueError(f"{p} is not writable")
        return p
    base = _nearest_existing(p.parent if str(p.parent) else Path("."))
    if not base.is_dir():
        raise ValueError(f"cannot create {p}: {base} is not a directory")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ValueError(f"cannot create {p}: {base} is not writable")
    return p


def check_output_dir(path: str | Path) -> Path:
    """A folder a command writes into: an existing writable folder, or one that can be made."""
    p = Path(path)
    if str(path) == "":
        raise ValueError("empty path")
    if p.exists() and not p.is_dir():
        raise ValueError(f"{p} exists and is not a directory")
    base = _nearest_existing(p)
    if not base.is_dir():
        raise ValueError(f"cannot create {p}: {base} is not a directory")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ValueError(f"{base} is not writable")
    return p


def _as_type(check):
    def parse(text: str) -> str:
        try:
            check(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        return text

    parse.__name__ = check.__name__.removeprefix("check_")
    return parse


output_file = _as_type(check_output_file)
output_dir = _as_type(check_output_dir)


def png_file(text: str) -> str:
    output_file(text)
    if Path(text).suffix.lower() != ".png":
        raise argparse.ArgumentTypeError(f"{text}: expected a .png file name")
    return text


def existing_file(text: str) -> str:
    if not Path(text).is_file():
        raise argparse.ArgumentTypeError(f"no such file {text}")
    return text


def existing_dir(text: str) -> str:
    if not Path(text).is_dir():
        raise argparse.ArgumentTypeError(f"no such directory {text}")
    return text


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends '(default: X)' where the help does not say it already; a flag unset by default and
    silent about it gets '(default: none)'. On/off switches are off unless given."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if re.search(r"default|required", text) or action.default is argparse.SUPPRESS or action.default is False:
            return text
        if action.default is None:
            return f"{text} (default: none)" if action.option_strings and action.nargs != 0 else text
        return super()._get_help_string(action)


class ArgumentParser(argparse.ArgumentParser):
    """Bad input gets one line, `PROG: error: MESSAGE (see PROG --help)`, and exit code 2 (argparse's
    usage block would bury it); subcommands made with add_subparsers inherit the class and formatter."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")
