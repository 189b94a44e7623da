"""The ``dlsq`` command: hostile YAML inputs are refused before the numerical stack is imported.

``main`` screens the YAML files named on the command line (``dlsq check`` paths,
``--requirements``, ``--rig``, ``--waivers``) with :func:`dlsq.input_limits.screen` -- oversized
files, alias bombs, self-referring aliases -- and answers exit code 2 at once; everything else
is ``dlsq.cli.main``.
"""
from __future__ import annotations

import gc
import sys

__all__ = ["main", "entry", "named_inputs"]

_COMMANDS = ("check", "qualify", "sweep", "list")
_OPTIONS = ("--requirements", "--rig", "--waivers")


def named_inputs(argv: list) -> list[str]:
    """The input paths a command line names (check's paths, --requirements, --rig, --waivers)."""
    if not argv or argv[0] not in _COMMANDS:
        return []
    named, opt = [], None
    for a in argv[1:]:
        if a.startswith("-"):
            key, eq, val = a.partition("=")
            opt = key if key in _OPTIONS else None
            if eq and opt:
                named.append(val)
                opt = None
            continue
        if opt is not None or (argv[0] == "check" and opt is None):
            named.append(a)
        if opt in ("--requirements", "--rig"):
            opt = None
    return named


def _format(file, line, field, message, value, expected) -> str:
    text = f"{file}:{line}: {field}: {message}" if line else f"{file}: {field}: {message}"
    if value is not None:
        text += f" (got {value!r})"
    return text + (f"; expected {expected}" if expected else "")


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    from dlsq.input_limits import screen

    hostile = screen(named_inputs(argv))
    if hostile:
        if len(hostile) == 1:
            print(f"dlsq {argv[0]}: bad input: {_format(*hostile[0])}", file=sys.stderr)
        else:
            print(f"dlsq {argv[0]}: bad input ({len(hostile)} issues):", file=sys.stderr)
            for h in hostile:
                print(f"  {_format(*h)}", file=sys.stderr)
        return 2
    from dlsq.cli import main as cli_main

    return cli_main(argv)


def entry() -> None:
    """The ``dlsq`` console script and ``python -m dlsq``: :func:`main`, then exit with its code.

    The process ends here, so its objects are frozen first (``gc.freeze``): the interpreter's final
    cyclic collections then skip them (measured: 45 -> 11 ms of every exit).  Every file the
    command writes is closed before :func:`main` returns, and the standard streams are flushed by
    the interpreter as before; only cyclic garbage is left to the end of the process."""
    code = main()
    gc.freeze()
    sys.exit(code)
