"""Tests of acopfbench/core/progress.py: progress log lines without a terminal (start, a heartbeat at
least every interval with done/total, rate and ETA, the end), metrics reported to sinks as they
are produced, and the interrupt check."""

from __future__ import annotations

import logging
import re
import time

import pytest

from acopfbench.core import progress
from acopfbench.core.progress import Interrupted, Progress, emit_metrics, metric_sink, stage


def test_progress_logs_start_heartbeats_and_end_without_a_bar(caplog):
    caplog.set_level(logging.INFO, logger="acopfbench.core.progress")
    with Progress(10, desc="label case22loop", unit="load", bar=False, interval=0.2) as p:
        for _ in range(4):
            time.sleep(0.12)
            p.update(1)
        time.sleep(0.5)  # one slow item: the heartbeat still reports
    msgs = [r.getMessage() for r in caplog.records]
    assert msgs[0] == "label case22loop: started (10 loads)"
    beats = [m for m in msgs[1:-1]]
    assert len(beats) >= 3, msgs
    assert any(re.search(r"4/10 loads \(40 %\), [\d.]+ loads/s, ETA [\d.]+ s", m) for m in beats), beats
    assert re.match(r"label case22loop: done 4/10 loads \(40 %\), [\d.]+ loads/s", msgs[-1]), msgs[-1]


def test_progress_iterate_counts_and_reports_postfix(caplog):
    caplog.set_level(logging.INFO, logger="acopfbench.core.progress")
    p = Progress(3, desc="train nn1", unit="epoch", bar=False, interval=0)
    assert list(p.iterate([1, 2, 3])) == [1, 2, 3]
    assert p.done == 3
    p.update(0, val_loss=0.125)
    assert "val_loss=0.125" in p.status()
    assert "done 3/3 epochs (100 %)" in caplog.records[-1].getMessage()


def test_metrics_reach_the_sink_with_step_and_timestamp():
    got = []
    emit_metrics({"lost": 1.0})  # no sink: nothing happens
    with metric_sink(lambda m, step, ts: got.append((m, step, ts))):
        t0 = int(time.time() * 1000)
        emit_metrics({"curve.nn1.train_loss": 0.5, "flag": True, "name": "x", "n": 3}, step=7)
        with stage("evaluate"):
            pass
    emit_metrics({"after": 1.0})
    assert got[0][0] == {"curve.nn1.train_loss": 0.5, "n": 3.0} and got[0][1] == 7 and got[0][2] >= t0
    assert set(got[1][0]) == {"time.evaluate_s"} and got[1][1] is None
    assert len(got) == 2


def test_check_interrupt_raises_after_a_swallowed_signal(monkeypatch):
    monkeypatch.setattr(progress, "_SIGNAL_RECEIVED", [])
    progress.check_interrupt()  # nothing received: no-op
    p = Progress(2, desc="solve", bar=False, interval=0)
    p.update(1)
    monkeypatch.setattr(progress, "_SIGNAL_RECEIVED", [15])  # SIGTERM came and was swallowed
    with pytest.raises(Interrupted) as ei:
        p.update(1)
    assert ei.value.signum == 15 and isinstance(ei.value, KeyboardInterrupt)
