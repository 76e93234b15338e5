"""The ``imumocap`` command: a thin argparse layer over the library.

Each subcommand lives in its own module under :mod:`imumocap.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``. Errors derived
from :class:`~imumocap.errors.ImuMocapError` become one line on stderr and the error's exit
code; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import re
import sys
import warnings
from collections.abc import Sequence

from imumocap import __version__, commands
from imumocap.errors import ImuMocapError

#: Subcommand run when none is named: the desktop app on the configured (default: demo) source.
DEFAULT_COMMAND = "run"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="imumocap",
        description="Ten wearable IMU sensors to a live, walking 3-D avatar and a laser-target "
        "game; headless replay, export and scoring of recorded sessions.",
    )
    parser.add_argument("--version", action="version", version=f"imumocap {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks for errors")
    parser.add_argument(
        "--config",
        dest="global_config",
        metavar="FILE",
        help="configuration file, for the commands that take one (same as their own --config)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(sub)
    for command in sub.choices.values():  # every subcommand's help as plain text
        _plain_text(command)
    return parser


_ROLE = re.compile(r":[a-z]+:`~?([^`]+)`")


def _plain(text: str | None) -> str | None:
    """Docstring markup (``literal``, :class:`~a.b.C`) as plain terminal text."""
    if not text:
        return text
    text = _ROLE.sub(lambda m: m.group(1).rsplit(".", 1)[-1], text)
    return text.replace("``", "")


def _plain_text(parser: argparse.ArgumentParser) -> None:
    parser.description = _plain(parser.description)
    parser.epilog = _plain(parser.epilog)
    for action in parser._actions:
        if isinstance(action.help, str):
            action.help = _plain(action.help)


def _first_positional(args: list[str]) -> str | None:
    """The first word that is not an option of the main parser (nor ``--config``'s value)."""
    skip = False
    for a in args:
        if skip:
            skip = False
        elif a == "--config":
            skip = True
        elif not a.startswith("-"):
            return a
    return None


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    known = set(_subcommands(parser))
    first = _first_positional(args_list)
    if (
        first is None
        and DEFAULT_COMMAND in known
        and not {"-h", "--help", "--version"} & set(args_list)
    ):
        args_list.append(DEFAULT_COMMAND)
    args = parser.parse_args(args_list)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    if args.global_config is not None:
        if getattr(args, "config", None) is None and hasattr(args, "config"):
            args.config = args.global_config
        elif not hasattr(args, "config") and args.command != "config":
            parser.error(f"{args.command} takes no configuration file")
    with warnings.catch_warnings():
        if not args.debug:
            warnings.showwarning = _one_line_warning
        return _run(args)


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _one_line_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: object = None,
    line: str | None = None,
) -> None:
    """Warnings meant for the user (imumocap's own) as one line, without a source location."""
    if category.__module__.startswith("imumocap"):
        print(f"imumocap: warning: {message}", file=sys.stderr)
    else:
        print(f"imumocap: warning: {category.__name__}: {message}", file=sys.stderr)


def _run(args: argparse.Namespace) -> int:
    try:
        return int(args.func(args) or 0)
    except ImuMocapError as e:
        if args.debug:
            raise
        print(f"imumocap: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("imumocap: interrupted", file=sys.stderr)
        return 130
