"""What the command-line entry points share: where the Hydra configs are, and how an entry point
ends on a user-input error or a signal (:func:`run_entry` for the Hydra entry points,
:func:`with_case` for the tools that take a case).

The configs live in the repository's top-level ``conf/`` (the source); the wheel ships the same
files as the package ``acopfbench.conf``.  :data:`CONFIG_PATH` is that folder in a source checkout
(editable install, ``PYTHONPATH``) and ``pkg://acopfbench.conf`` in an installed package, so the
Hydra entry points work from any working directory either way.
"""

from __future__ import annotations

import sys

from acopfbench.core.errors import InputError

from acopfbench.core.confpath import config_path  # noqa: E402  (re-exported)

CONFIG_PATH = config_path()

EXIT_INPUT_ERROR = 2  # a user-input error (bad case file, setting, damaged cache): one line on stderr


def exit_code_for_signal(signum: int) -> int:
    """The shell's convention for a process ended by signal ``signum``: 128 + signum."""
    return 128 + int(signum)


def run_entry(fn, prog: str):
    """Call the entry point ``fn()``; an :class:`~acopfbench.core.errors.InputError` that escapes it
    ends the process with status 2 and one line ``<prog>: error: <message>`` on stderr, a signal
    turned into :class:`~acopfbench.core.progress.Interrupted` (or Ctrl-C) with 128 + signal number
    after any sweep parent run still open in this process is ended as KILLED."""
    from acopfbench.core.progress import Interrupted
    from acopfbench.tracking.sweep_parent import close_open_sweep
    try:
        return fn()
    except InputError as exc:
        close_open_sweep("FAILED")
        print(f"{prog}: error: {exc}", file=sys.stderr)
        raise SystemExit(EXIT_INPUT_ERROR) from None
    except KeyboardInterrupt as exc:
        import signal
        signum = exc.signum if isinstance(exc, Interrupted) else signal.SIGINT
        close_open_sweep("KILLED")
        print(f"{prog}: interrupted by {signal.Signals(signum).name}", file=sys.stderr)
        raise SystemExit(exit_code_for_signal(signum)) from None


def with_case(case: str, work, modify=None) -> int:
    """``work(net)`` on the network of ``case`` (a bundled name or a MATPOWER path) with the
    modifications ``modify`` applied (:mod:`acopfbench.grid.modify`), returning its exit status;
    unreadable or invalid input (any :class:`~acopfbench.core.errors.InputError`, from
    reading the case or from ``work``) prints one line ``error: <file:line: message>`` on stderr
    and returns status 2."""
    from acopfbench.grid.cases import load_case
    from acopfbench.grid.modify import apply_modifications
    try:
        return work(apply_modifications(load_case(case), modify))
    except InputError as exc:
        print_input_error(exc)
        return EXIT_INPUT_ERROR


def print_input_error(exc: BaseException) -> None:
    """Print ``error: <message>`` to stderr as exactly one line (the command-line tools' report of
    an :class:`~acopfbench.core.errors.InputError`, before they exit with status 2)."""
    print("error: " + " ".join(str(exc).split("\n")).strip(), file=sys.stderr)
