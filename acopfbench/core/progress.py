"""Logging and progress of long steps, and metrics reported as they are produced.

Library code logs through :mod:`logging` (``logging.getLogger(__name__)``), never ``print``, so
that Hydra's job log (``<run dir>/acopfbench.log``) holds the run's story and ``hydra.verbose``
works.  A long step reports its progress through :class:`Progress`:

* in a terminal (stderr is a TTY) a tqdm bar;
* in any case a log line when the step starts and when it ends (done/total, time, rate), and,
  when no bar is shown, one at least every :data:`INTERVAL_S` seconds in between (done/total,
  rate, ETA), written by a timer thread so that one slow item does not silence the log.

SIGINT and SIGTERM, once :func:`install_signal_handlers` ran, raise :class:`Interrupted` (a
KeyboardInterrupt) in the main thread, and again at the next :meth:`Progress.update` where a
library swallowed it; inside :func:`signals_deferred` they are held until the block ends (steps
that must not be split: a run created and its id kept, a status written in two places).  A long
step that counts nothing (a method's ``predict``) logs that it is still running
(:func:`still_running`).

Metrics produced during a run (training losses per epoch, the times of the stages) go to
:func:`emit_metrics`; the tracker of the run registers itself with :func:`metric_sink` and sends
them to MLflow as they come, each with its own timestamp and step.

How a long loop uses it (``dataset.build_dataset`` labelling its shards, for example)::

    with Progress(total=n_loads, desc=f"label {net.name}", unit="load", bar=progress) as bar:
        for _, n, _ in Parallel(return_as="generator_unordered")(jobs):
            bar.update(n)
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import threading
import time
from typing import Callable, Iterable

log = logging.getLogger(__name__)

INTERVAL_S = float(os.environ.get("ACOPFBENCH_PROGRESS_INTERVAL", "30"))


def is_terminal() -> bool:
    """Whether stderr is a terminal (then progress bars are shown)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _duration(s: float) -> str:
    s = max(0.0, float(s))
    if s < 60:
        return f"{s:.1f} s"
    m, s = divmod(int(round(s)), 60)
    if m < 60:
        return f"{m} min {s:02d} s"
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min"


# ------------------------------------------------------------------------------------------------
# interrupts
# ------------------------------------------------------------------------------------------------

class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM received: raised in the main thread by the handlers of
    :func:`install_signal_handlers` (a KeyboardInterrupt, so that joblib and the like stop their
    workers as they do for Ctrl-C)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


_SIGNAL_RECEIVED: list[int] = []
# depth of signals_deferred blocks; whether the first signal was raised (not only recorded)
_DEFER = {"depth": 0, "raised": False}


def signal_received() -> int | None:
    """The first SIGINT/SIGTERM received by this process since the handlers were installed."""
    return _SIGNAL_RECEIVED[0] if _SIGNAL_RECEIVED else None


def _on_signal(signum, frame):
    first = not _SIGNAL_RECEIVED
    _SIGNAL_RECEIVED.append(signum)
    # a second signal while the first is being handled (the run being ended as KILLED): ignored,
    # so that the record is completed; a third one ends the process at once
    if len(_SIGNAL_RECEIVED) >= 3:
        os._exit(128 + int(signum))
    if first and not _DEFER["depth"]:
        _DEFER["raised"] = True
        raise Interrupted(signum)


def signals_handled() -> bool:
    """Whether this process's SIGINT handler is :func:`install_signal_handlers`' (then every real
    SIGINT or SIGTERM is recorded, :func:`signal_received`, and a KeyboardInterrupt raised while
    none was received came from code, not from a signal)."""
    try:
        return signal.getsignal(signal.SIGINT) is _on_signal
    except (ValueError, AttributeError):
        return False


@contextlib.contextmanager
def signals_deferred():
    """Inside the block SIGINT and SIGTERM are recorded but not raised; the first one is raised
    (:class:`Interrupted`) when the block ends without an error, unless it was raised already.  For
    a few steps that must not be split by a signal (an MLflow run created and its id kept; a job's
    status written to its run directory and to MLflow); a third signal still ends the process."""
    _DEFER["depth"] += 1
    try:
        yield
    finally:
        _DEFER["depth"] -= 1
    if not _DEFER["depth"] and _SIGNAL_RECEIVED and not _DEFER["raised"]:
        _DEFER["raised"] = True
        raise Interrupted(_SIGNAL_RECEIVED[0])


def check_interrupt() -> None:
    """Raise :class:`Interrupted` when a signal came: a signal can be swallowed where it arrived
    (IPOPT, inside CasADi, turns the exception into a stopped solve), so long loops check here,
    at every :meth:`Progress.update`."""
    if _SIGNAL_RECEIVED:
        raise Interrupted(_SIGNAL_RECEIVED[0])


def install_signal_handlers() -> None:
    """SIGINT and SIGTERM raise :class:`Interrupted` (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _on_signal)


# ------------------------------------------------------------------------------------------------
# progress of long steps
# ------------------------------------------------------------------------------------------------

class Progress:
    """Progress of one step of ``total`` items (``unit``): a tqdm bar when ``bar`` is true (None:
    when stderr is a terminal) and log lines on ``logger`` at the start, at the end and, without a
    bar, at least every ``interval`` seconds (default :data:`INTERVAL_S`).  Use as a context
    manager, or call :meth:`close`; :meth:`iterate` wraps an iterable."""

    def __init__(self, total: int | None, desc: str, unit: str = "it", logger: logging.Logger | None = None,
                 bar: bool | None = None, interval: float | None = None):
        self.total = None if total is None else int(total)
        self.desc, self.unit = desc, unit
        self._units = unit if unit.endswith("s") else unit + "s"
        self.log = logger or log
        self.interval = INTERVAL_S if interval is None else float(interval)
        self.done = 0
        self.postfix: dict = {}
        self.t0 = time.perf_counter()
        self._closed = False
        self._lock = threading.Lock()
        self._bar = None
        if is_terminal() if bar is None else bar:
            from tqdm import tqdm
            self._bar = tqdm(total=self.total, desc=desc, unit=unit, leave=False, dynamic_ncols=True)
        self.log.info("%s: started (%s %s)", desc, "?" if self.total is None else self.total, self._units)
        self._stop = threading.Event()
        self._thread = None
        if self._bar is None and self.interval > 0:
            self._thread = threading.Thread(target=self._heartbeat, name=f"progress:{desc}", daemon=True)
            self._thread.start()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(ok=exc_type is None)

    def iterate(self, items: Iterable):
        """Yield from ``items``, counting one item each."""
        try:
            for x in items:
                yield x
                self.update(1)
        finally:
            self.close()

    def update(self, n: int = 1, **postfix) -> None:
        check_interrupt()
        with self._lock:
            self.done += int(n)
            if postfix:
                self.postfix.update(postfix)
        if self._bar is not None:
            if postfix:
                self._bar.set_postfix({k: _fmt(v) for k, v in postfix.items()}, refresh=False)
            self._bar.update(n)

    def status(self) -> str:
        """``done/total (pct), rate, ETA`` and the latest postfix values."""
        el = time.perf_counter() - self.t0
        with self._lock:
            done, post = self.done, dict(self.postfix)
        rate = done / el if el > 0 else 0.0
        parts = [f"{done}/{'?' if self.total is None else self.total} {self._units}"]
        if self.total:
            parts[0] += f" ({100.0 * done / self.total:.0f} %)"
        parts.append(f"{rate:.3g} {self._units}/s" if rate >= 0.01 else f"{60 * rate:.3g} {self._units}/min")
        if self.total and 0 < done < self.total and rate > 0:
            parts.append(f"ETA {_duration((self.total - done) / rate)}")
        parts.append(f"elapsed {_duration(el)}")
        parts += [f"{k}={_fmt(v)}" for k, v in post.items()]
        return ", ".join(parts)

    def _heartbeat(self) -> None:
        while not self._stop.wait(self.interval):
            self.log.info("%s: %s", self.desc, self.status())

    def close(self, ok: bool = True) -> None:
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._bar is not None:
            self._bar.close()
        self.log.info("%s: %s %s", self.desc, "done" if ok else "stopped", self.status())


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


@contextlib.contextmanager
def still_running(desc: str, logger: logging.Logger | None = None, interval: float | None = None, note: str = ""):
    """A step that reports no progress of its own (a method's ``fit`` or ``predict``): a log line
    ``<desc>: still running, elapsed <time><note>`` every ``interval`` seconds (default
    :data:`INTERVAL_S`; 0: none) while the block runs, from a timer thread."""
    lg = logger or log
    every = INTERVAL_S if interval is None else float(interval)
    stop = threading.Event()
    t0 = time.perf_counter()

    def beat() -> None:
        while not stop.wait(every):
            lg.info("%s: still running, elapsed %s%s", desc, _duration(time.perf_counter() - t0), note)

    thread = threading.Thread(target=beat, name=f"running:{desc}", daemon=True) if every > 0 else None
    if thread is not None:
        thread.start()
    try:
        yield
    finally:
        stop.set()


# ------------------------------------------------------------------------------------------------
# metrics as they are produced
# ------------------------------------------------------------------------------------------------

MetricSink = Callable[[dict, "int | None", int], None]
_SINKS: list[MetricSink] = []


def emit_metrics(metrics: dict, step: int | None = None) -> None:
    """Report numeric ``metrics`` now (timestamp in ms taken here) to every registered sink; a
    no-op when none is registered (a library caller, a worker process)."""
    if not _SINKS:
        return
    ts = int(time.time() * 1000)
    vals = {k: float(v) for k, v in metrics.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
    for sink in list(_SINKS):
        try:
            sink(vals, step, ts)
        except Exception:  # a tracking failure must not stop the run; the tracker reports it
            log.debug("metric sink failed", exc_info=True)


@contextlib.contextmanager
def metric_sink(sink: MetricSink):
    """Register ``sink(metrics, step, timestamp_ms)`` for the duration of the block."""
    _SINKS.append(sink)
    try:
        yield sink
    finally:
        _SINKS.remove(sink)


@contextlib.contextmanager
def stage(name: str, logger: logging.Logger | None = None):
    """Log the start and end of a stage of a run and report its wall time as the metric
    ``time.<name>_s``."""
    lg = logger or log
    lg.info("%s: started", name)
    t0 = time.perf_counter()
    try:
        yield
    finally:
        dt = time.perf_counter() - t0
        lg.info("%s: finished in %s", name, _duration(dt))
        emit_metrics({f"time.{name}_s": dt})
