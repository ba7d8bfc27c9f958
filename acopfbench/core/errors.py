"""The project's exception types.

Every error caused by what a user gave (a case file, a configuration value, a damaged cache) is an
:class:`InputError`, so a library caller can catch one type and the command-line tools turn each
one into exit status 2 and one line on stderr.  The message says which file, key or value is at
fault and what was expected.
"""

from __future__ import annotations


class InputError(ValueError):
    """Root of every user-input error of acopfbench (bad file, bad setting, damaged cache)."""


class ConfigError(InputError):
    """A configuration value that cannot run (named by its key), found before any work starts."""


class CacheIntegrityError(InputError):
    """A cached dataset file that fails verification (missing, truncated, altered) and cannot be
    rebuilt here (read-only cache); the message names the file and the command that repairs it."""


class DatasetError(InputError):
    """A dataset that cannot serve the requested run (every sample infeasible, no local optimum
    for ``local_frac > 0``, ...); the message says what was found and what to change."""


class NetworkError(InputError):
    """A case that parses but cannot be modelled (e.g. unsupported cost model, no reference bus)."""


class CertificateError(InputError):
    """A certificate that cannot be built as asked (unknown relaxation kind or solver setting)."""


class ReportError(InputError):
    """A report that has nothing to read (no such MLflow experiment or sweep, no runs selected);
    the message says what was looked for and which command makes the runs."""


class TrackingStoreError(InputError):
    """An MLflow tracking store that cannot be used as asked: a sqlite path that is a folder, a file
    that is not MLflow's store (empty where it must be read, not sqlite, another program's
    database), a damaged or truncated store, a tracking server that does not answer; the message
    names the store and what is wrong."""


class MethodError(InputError):
    """A method's own code failed (raised in ``fit``, ``predict`` or its final step, called
    ``sys.exit`` or raised ``KeyboardInterrupt`` without a signal, ran past ``method.timeout_s``) or broke the
    method contract (``docs/METHOD_CONTRACT.md``: a prediction of the wrong shape, NaN in a start,
    IPOPT called on a test load); the message names the method and, for a plugin, its package."""


class MethodContractError(MethodError):
    """A method's output that breaks the method contract (checked by the harness)."""


class MethodTimeoutError(MethodError):
    """A method whose ``fit`` and ``predict`` together ran past ``method.timeout_s``."""
