"""`lbg-net` command line.

Each sub-command lives in its own module under :mod:`lbg_net.commands` and exposes
``register(subparsers)``; modules are discovered here so adding a command never
touches this file. Command modules import heavy dependencies inside their
handlers, so ``lbg-net --help`` stays fast.

Manners for every command: ``--version``, ``--log-level`` (inherited by launched
services), help with defaults shown, and no :class:`~lbg_net.errors.LbgError`
reaching the user as a traceback: it is printed as ``lbg-net COMMAND: message``
(exit 2).
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

from lbg_net import commands
from lbg_net.errors import LbgError
from lbg_net.logsetup import LEVELS, LOG_ENV


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Defaults shown after each option's help, except where there is none to show
    (None, a flag's False) or the help already says it ("default")."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "default" in text:
            return text
        return super()._get_help_string(action)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("lbg-net")
    except PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lbg-net",
        description="Learning-based haptic guidance over Zenoh.",
        formatter_class=_Help,
    )
    parser.add_argument("--version", action="version", version=f"lbg-net {_version()}")
    parser.add_argument("--log-level", choices=LEVELS, default=None, type=str.upper,
                        help=f"log level of this process and the services it launches (default: ${LOG_ENV} or INFO)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    add_parser = sub.add_parser

    def add_with_defaults(name, **kwargs):
        kwargs.setdefault("formatter_class", _Help)
        return add_parser(name, **kwargs)

    sub.add_parser = add_with_defaults
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.log_level:
        os.environ[LOG_ENV] = args.log_level  # setup_logging() and launched services read it
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except LbgError as exc:
        print(f"lbg-net {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
