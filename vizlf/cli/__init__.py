"""The ``vizlf`` command line.

Subcommands are discovered, not listed: every module ``cmd_<name>.py`` of
this package defines ``register(subparsers)`` adding ``vizlf <name>``, and
every ``bench_<name>.py`` adds ``vizlf bench <name>`` (see
:mod:`vizlf.cli.cmd_bench`).  Handlers are set with
``parser.set_defaults(func=handler)`` and return an exit code.  Command
modules import pyvista/Qt only inside their handlers.

Errors: a :class:`~vizlf._validation.VizlfError` prints one line
``vizlf: error: <message>`` on stderr and exits 2, so do file-system errors
and the RecursionError/OverflowError of hostile input that no reader
caught.  SIGINT exits 130 and SIGTERM 143, within a second
(:mod:`vizlf._signals`).
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from vizlf import __version__, _io, _signals
from vizlf._validation import VizlfError, one_line


def discover(prefix: str) -> list:
    """The modules of this package named ``<prefix><name>``, sorted by name."""
    names = sorted(m.name for m in pkgutil.iter_modules(__path__)
                   if m.name.startswith(prefix) and len(m.name) > len(prefix))
    return [importlib.import_module(f"{__name__}.{n}") for n in names]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vizlf",
        description="Two-plane light fields: visibility fields and relighting "
                    "(Blais 1998), measured.  Without a command: a summary of "
                    "the default scene (vizlf info).")
    parser.add_argument("--version", action="version", version=f"vizlf {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in discover("cmd_"):
        module.register(sub)
    return parser


def main(argv=None) -> int:
    """Run the command line; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    previous = _signals.install()
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
            if getattr(args, "func", None) is None:
                args = parser.parse_args(argv + ["info"])
        except SystemExit as exc:  # --help, --version, usage errors (2)
            return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
        return int(args.func(args) or 0)
    except VizlfError as exc:
        return _error(one_line(exc))
    except OSError as exc:
        # The file system refused something the user named (a camera file, an
        # output folder): a user error, not a crash.
        where = f"{exc.filename}: " if exc.filename else ""
        return _error(f"{where}{exc.strerror or exc}")
    except RecursionError:
        return _error("input nested too deeply to read")
    except OverflowError as exc:
        return _error(f"a number in the input is out of range ({one_line(exc)})")
    except KeyboardInterrupt as exc:
        print("vizlf: interrupted", file=sys.stderr)
        return _signals.exit_code(exc)
    finally:
        _signals.uninstall(previous)
        _io.forget_inputs()


def _error(message: str) -> int:
    print(f"vizlf: error: {message}", file=sys.stderr)
    return 2
