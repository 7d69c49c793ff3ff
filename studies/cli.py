"""The ``axbycz`` command line.

Each subcommand is a module of :mod:`studies.commands` defining ``NAME``,
``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``; they are found
automatically, so adding a command touches no shared file.
"""

from __future__ import annotations

import os

# The work is many small matrix operations, for which multithreaded BLAS costs more
# than it gains (5-40x slower measured on a loaded 2-core machine); one thread
# unless the user's environment says otherwise. Must precede the first numpy import.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import pkgutil  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402

from . import commands  # noqa: E402

__all__ = ["main", "build_parser"]


def _commands():
    mods = []
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if not info.name.startswith("_"):
            mods.append(importlib.import_module(f"{commands.__name__}.{info.name}"))
    return sorted(mods, key=lambda m: getattr(m, "ORDER", 50))


def build_parser(command=None):
    """The ``axbycz`` parser.

    ``command``: the one subcommand whose options are added (:func:`main` passes the one named on
    the command line, so that a run imports what that command's options need, not what every
    command's do; ``""`` for none, as ``axbycz --help``); None: every subcommand's.
    """
    parser = argparse.ArgumentParser(
        prog="axbycz",
        description="Calibrate dual-robot systems: A X B = Y C Z (hand-eye X, robot-robot Y, "
        "flange-tool Z).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for mod in _commands():
        # argparse %-formats help strings: a literal "95%" must not be read as a format.
        description = getattr(mod, "DESCRIPTION", mod.HELP)  # a longer text where a command has one
        p = sub.add_parser(mod.NAME, help=mod.HELP.replace("%", "%%"), description=description)
        if command is None or mod.NAME == command:
            mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    # A warning that carries command-line advice (relax.errors.ConvergenceWarning) is printed
    # with it rather than with the Python argument its message names.
    return f"axbycz: warning: {getattr(message, 'cli', message)}\n"


def _bare_options_spelled_out(parser, argv):
    """``--robust FILE`` with ``--robust`` taking an optional METHOD would read FILE as the method.

    argparse consumes the token after an ``nargs="?"`` option whatever it is; where that option
    has ``choices`` and the token looks like a path (a dot or a separator, which no choice has)
    rather than a misspelt choice, the option was given bare, so its ``const`` is written out
    (``--robust=consensus+huber FILE``) and FILE stays a positional.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    subparsers = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not argv or not subparsers or argv[0] not in subparsers[0].choices:
        return argv
    options = subparsers[0].choices[argv[0]]._option_string_actions
    out = argv[:1]
    for token, following in zip(argv[1:], argv[2:] + [None]):
        action = options.get(token)
        bare = (
            action is not None
            and action.nargs == "?"
            and action.choices is not None
            and following is not None
            and following not in action.choices
            and not following.startswith("-")
            and ("." in following or os.sep in following)
        )
        out.append(f"{token}={action.const}" if bare else token)
    return out


def main(argv=None) -> int:
    """Run the command line; returns the exit status.

    0 ok or warning, 2 bad input, 3 inconsistent data, 4 undetermined (``relax.quality.EXIT_CODES``;
    ``repair`` exits 1 when no hypothesis makes the data fit).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    # The top-level parser has no option taking a value, so the first positional is the command.
    parser = build_parser(next((a for a in argv if not a.startswith("-")), ""))
    args = parser.parse_args(_bare_options_spelled_out(parser, argv))
    warnings.formatwarning = _one_line_warning
    from relax.errors import DegenerateMotionError
    from relax.quality import BAD_INPUT, EXIT_CODES

    try:
        return int(args._run(args) or 0)
    except (ValueError, OSError, KeyError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"axbycz: error: {msg}", file=sys.stderr)
        # Motions that cannot determine X, Y, Z are the "undetermined" verdict, not bad input.
        if isinstance(exc, DegenerateMotionError):
            return EXIT_CODES["undetermined"]
        return BAD_INPUT
    except KeyboardInterrupt:
        print("axbycz: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
