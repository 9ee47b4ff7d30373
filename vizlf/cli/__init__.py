"""The ``vizlf`` command line.

Subcommands are discovered, not listed: every module ``cmd_<name>.py`` of
this package defines ``register(subparsers)`` adding ``vizlf <name>``, and
every ``bench_<name>.py`` adds ``vizlf bench <name>`` (see
:mod:`vizlf.cli.cmd_bench`).  Handlers are set with
``parser.set_defaults(func=handler)`` and return an exit code.  Command
modules import pyvista/Qt only inside their handlers.

Errors: a :class:`~vizlf.errors.VizlfError` prints one line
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

import shtab

from vizlf import __version__, _io, _signals
from vizlf._validation import one_line
from vizlf.cli._common import set_verbosity
from vizlf.errors import VizlfError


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
    _add_verbosity(parser, argparse.SUPPRESS)
    shtab.add_argument_to(parser, ["--print-completion"],
                          help="print a shell completion script (bash, zsh or tcsh), e.g. "
                               "'vizlf --print-completion bash > ~/.local/share/"
                               "bash-completion/completions/vizlf'")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in discover("cmd_"):
        module.register(sub)
    for command in _subcommands(parser):
        _add_verbosity(command, argparse.SUPPRESS)
    parser.set_defaults(verbose=0, quiet=0)
    return parser


def _add_verbosity(parser, default) -> None:
    # Accepted before and after the command (vizlf -q info, vizlf info -q);
    # SUPPRESS keeps a subcommand's absent flag from resetting the main one.
    parser.add_argument("-v", "--verbose", action="count", default=default,
                        help="say more: each step's duration")
    parser.add_argument("-q", "--quiet", action="count", default=default,
                        help="say less: no progress bars or notes, only results, "
                             "warnings and errors")


def _subcommands(parser):
    """Every (sub)command parser below ``parser``, depth first."""
    for action in parser._subparsers._group_actions if parser._subparsers else ():
        for child in dict.fromkeys(action.choices.values()):
            yield child
            yield from _subcommands(child)


def main(argv=None) -> int:
    """Run the command line; returns the exit code.

    Called as the program (``argv`` None), an interrupted command ends the
    process at once after its cleanup: the interpreter's teardown of numba,
    Embree and VTK would otherwise take the signal past its second."""
    code = _run(list(sys.argv[1:] if argv is None else argv))
    if argv is None and code in _signals.EXIT_CODES.values():
        _signals.exit_now(code)
    return code


def _run(argv: list) -> int:
    previous = _signals.install()
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
            if getattr(args, "func", None) is None:
                args = parser.parse_args(argv + ["info"])
        except SystemExit as exc:  # --help, --version, usage errors (2)
            return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
        set_verbosity(args.verbose - args.quiet)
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
        set_verbosity(0)  # -q/-v hold for one command (main runs many in tests)


def _error(message: str) -> int:
    print(f"vizlf: error: {message}", file=sys.stderr)
    return 2
