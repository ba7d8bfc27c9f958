"""What the command-line entry points share: where the Hydra configs are, and how an entry point
ends on a user-input error or a signal (:func:`run_entry` for the Hydra entry points,
:func:`with_case` for the tools that take a case).

The configs live in the repository's top-level ``conf/`` (the source); the wheel ships the same
files as the package ``acopfbench.conf``.  :data:`CONFIG_PATH` is that folder in a source checkout
(editable install, ``PYTHONPATH``) and ``pkg://acopfbench.conf`` in an installed package, so the
Hydra entry points work from any working directory either way.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

from acopfbench.core.confpath import config_path
from acopfbench.core.errors import InputError

CONFIG_PATH = config_path()

EXIT_INPUT_ERROR = 2  # a user-input error (bad case file, setting, damaged cache): one line on stderr


def exit_code_for_signal(signum: int) -> int:
    """The shell's convention for a process ended by signal ``signum``: 128 + signum."""
    return 128 + int(signum)


#: Whether the Hydra task function of this process has started its job (an error before that is
#: Hydra's composition of the user's overrides: a user-input error).
_JOB = {"started": False}


def job_started() -> None:
    """Called first by a Hydra task function: errors from here on are the job's own."""
    _JOB["started"] = True


def run_entry(fn, prog: str, schema=None):
    """Call the entry point ``fn()``; an :class:`~acopfbench.core.errors.InputError` that escapes it
    ends the process with status 2 and one line ``<prog>: error: <message>`` on stderr, and so does
    Hydra's refusal of an override (an unknown key, a wrong type, no such group option: its
    exception is let through by ``HYDRA_FULL_ERROR`` while this runs, unless the user set that
    variable; ``schema`` is the structured config the nearest known key is looked for in); a
    signal turned into :class:`~acopfbench.core.progress.Interrupted` (or Ctrl-C) ends it with
    128 + signal number, after any sweep parent run still open in this process is ended as KILLED."""
    from acopfbench.core.progress import Interrupted
    from acopfbench.tracking.sweep_parent import close_open_sweep
    user_full_error = os.environ.get("HYDRA_FULL_ERROR")
    if user_full_error is None:
        os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        return fn()
    except InputError as exc:
        close_open_sweep("FAILED")
        print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
        raise SystemExit(EXIT_INPUT_ERROR) from None
    except KeyboardInterrupt as exc:
        import signal
        signum = exc.signum if isinstance(exc, Interrupted) else signal.SIGINT
        close_open_sweep("KILLED")
        print(f"{prog}: interrupted by {signal.Signals(signum).name}", file=sys.stderr)
        raise SystemExit(exit_code_for_signal(signum)) from None
    except Exception as exc:
        if user_full_error is not None or _JOB["started"] or not _is_override_error(exc):
            raise
        close_open_sweep("FAILED")
        print(f"{prog}: error: {override_error_line(exc, schema)}", file=sys.stderr)
        raise SystemExit(EXIT_INPUT_ERROR) from None
    finally:
        if user_full_error is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)


def _is_override_error(exc: BaseException) -> bool:
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException
    return isinstance(exc, (HydraException, OmegaConfBaseException))


def override_error_line(exc: BaseException, schema=None) -> str:
    """Hydra's refusal of an override as one line; for a key the config does not have, the nearest
    known key of ``schema`` (for a ``method.*`` key, the parameters the built-in methods declare)
    and where free-form values go (never Hydra's ``+key`` suggestion, which would add the typo)."""
    import re

    from omegaconf.errors import ConfigAttributeError, ConfigKeyError, OmegaConfBaseException
    cause = exc.__cause__
    m = re.match(r"Could not override '([^']+)'", str(exc))
    key = m.group(1) if m else getattr(cause, "full_key", None)
    if isinstance(cause, (ConfigKeyError, ConfigAttributeError)) and key and "not in" in str(cause):
        from acopfbench.app.settings import renamed_line
        if renamed_line(key.lstrip("+~")):
            return renamed_line(key.lstrip("+~"))
        if method_key_line(key.lstrip("+~")):
            return method_key_line(key.lstrip("+~"))
        near = ""
        if schema is not None:
            from acopfbench.app.settings import schema_keys
            from acopfbench.core.checks import nearest
            known = list(schema_keys(schema))
            if key.startswith("method."):
                from acopfbench.learning.methods.registry import builtin_parameters
                known += [f"method.{p}" for p in builtin_parameters()]
            hit = nearest(key, known)
            near = f"; did you mean {hit}?" if hit else ""
        return (f"{key}: no such setting{near} (a free-form value goes under extra: "
                f"++extra.{key.rsplit('.', 1)[-1]}=...)")
    parts = [str(exc).split("Config search path")[0]] + ([str(cause)] if isinstance(cause, OmegaConfBaseException) else [])
    skip = ("full_key:", "object_type=", "reference_type=", "To append")
    return " ".join(line.strip() for p in parts for line in p.splitlines() if line.strip()
                    and not line.strip().startswith(skip))


def method_key_line(key: str) -> str | None:
    """The one-line refusal of ``method.<p>`` where ``p`` is a parameter of other built-in methods
    than the selected one (their classes declare it), naming them; else None."""
    if not key.startswith("method.") or key.count(".") != 1:
        return None
    from acopfbench.learning.methods.registry import METHODS
    p = key.split(".", 1)[1]
    owners = sorted(n for n in METHODS if p in (METHODS[n].param_defaults or {}))
    if not owners:
        return None
    return (f"{key}: not a setting of the selected method ({p} is a setting of "
            f"{', '.join(f'method={n}' for n in owners)})")


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` as exactly one line."""
    return " ".join(str(exc).split("\n")).strip()


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line ``<prog>: error: <message>`` and exit
    status 2 (argparse's own adds the usage lines)."""

    def error(self, message: str):
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(EXIT_INPUT_ERROR)


def non_negative_int(text: str) -> int:
    """An argparse type: an integer >= 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected an integer >= 0") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected an integer >= 0")
    return v


def warnings_to_stderr() -> None:
    """Show the package's warnings (a corrected network, ...) on stderr as ``warning: <message>``
    where no logging is configured (the argparse tools; a Hydra app has its own handlers)."""
    pkg = logging.getLogger("acopfbench")
    if logging.getLogger().handlers or any(isinstance(h, _PrefixHandler) for h in pkg.handlers):
        return
    pkg.addHandler(_PrefixHandler(sys.stderr))


class _PrefixHandler(logging.StreamHandler):
    """``warning: <message>`` (the level in lower case before the message), WARNING and above."""

    def __init__(self, stream):
        super().__init__(stream)
        self.setLevel(logging.WARNING)

    def format(self, record: logging.LogRecord) -> str:
        return f"{record.levelname.lower()}: {record.getMessage()}"


def with_case(case: str, work, modify=None) -> int:
    """``work(net)`` on the network of ``case`` (a bundled name or a MATPOWER path) with the
    modifications ``modify`` applied (:mod:`acopfbench.grid.modify`), returning its exit status;
    unreadable or invalid input (any :class:`~acopfbench.core.errors.InputError`, from
    reading the case or from ``work``) prints one line ``error: <file:line: message>`` on stderr
    and returns status 2."""
    from acopfbench.grid.cases import load_case
    from acopfbench.grid.modify import apply_modifications
    warnings_to_stderr()
    try:
        return work(apply_modifications(load_case(case), modify))
    except InputError as exc:
        print_input_error(exc)
        return EXIT_INPUT_ERROR


def print_input_error(exc: BaseException) -> None:
    """Print ``error: <message>`` to stderr as exactly one line (the command-line tools' report of
    an :class:`~acopfbench.core.errors.InputError`, before they exit with status 2)."""
    print("error: " + one_line(exc), file=sys.stderr)
