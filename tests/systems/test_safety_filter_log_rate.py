"""SafetyFilter's status-change lines are rate-limited on its own clock (context time):
a flood of changes prints at most LOG_PER_WINDOW lines per new status per second, says
when it stops printing and how many it did not print, and counts every change."""

import logging
import re

from pydrake.systems.analysis import Simulator

from drake_phri.systems.safety_filter import (
    LOG_PER_WINDOW,
    LOG_WINDOW,
    LogRateLimiter,
    SafetyFilter,
    SafetyStatus,
)

UPDATE = 0.005  # s, the filter's update period
SUMMARY = re.compile(r"(\d+) more changes to (\w+) in \[([\d.]+), ([\d.]+)\) s were not printed")


def _flapping_filter(seconds: float, caplog) -> tuple[SafetyFilter, int, list[logging.LogRecord]]:
    """A filter whose status age flips between fresh and stale before every update for
    `seconds`: one change per update. Returns the filter, the changes, the records."""
    system = SafetyFilter([0.1, 0.1, 0.2], 0.25, 60.0, update_period=UPDATE)
    context = system.CreateDefaultContext()
    system.GetInputPort("action").FixValue(context, [0.05, 0.0, 0.0])
    system.GetInputPort("wrist_wrench").FixValue(context, [0, 0, 0, 0, 0, -10.0])
    system.GetInputPort("status_age").FixValue(context, [0.0])
    simulator = Simulator(system, context)
    changes = 0
    with caplog.at_level(logging.INFO, logger="drake_phri.safety"):
        simulator.AdvanceTo(1e-6)  # the update at t = 0: "starts OK"
        k = 1
        while k * UPDATE <= seconds + 1e-9:
            stale = k % 2 == 1
            system.GetInputPort("status_age").FixValue(context, [0.6 if stale else 0.0])
            simulator.AdvanceTo(k * UPDATE + 1e-6)  # the update at k UPDATE
            changes += 1
            status = SafetyStatus(int(system.GetOutputPort("safety_status").Eval(context)[0]))
            assert status == (SafetyStatus.STALE if stale else SafetyStatus.OK)
            k += 1
        system.log_limiter.flush(context.get_time(), final=True)
    records = [r for r in caplog.records if r.name == "drake_phri.safety"]
    return system, changes, records


def test_a_flood_of_status_changes_prints_a_bounded_number_of_lines_and_counts_all(caplog):
    system, changes, records = _flapping_filter(3.0, caplog)
    assert changes == 600
    messages = [r.getMessage() for r in records]
    printed = [text for text in messages if "OK -> STALE" in text or "STALE -> OK" in text]
    # Unlimited, 600 lines (200 a second); now 5 per kind per 1 s window: 3 windows x 2.
    assert len(printed) == 3 * 2 * LOG_PER_WINDOW, messages
    # Per window and kind, one "counted, not printed" line, and one summary at its end.
    assert sum("are counted, not printed" in text for text in messages) == 3 * 2
    summaries = [SUMMARY.search(text) for text in messages if "were not printed" in text]
    assert len(summaries) == 3 * 2 and all(summaries), messages
    suppressed = sum(int(match.group(1)) for match in summaries)
    assert len(printed) + suppressed == changes  # every change printed or counted
    assert system.log_limiter.printed == {
        "changes to STALE": 3 * LOG_PER_WINDOW,
        "changes to OK": 3 * LOG_PER_WINDOW,
    }
    assert sum(system.log_limiter.suppressed.values()) == suppressed
    # Any 1 s of the filter's clock holds at most 5 changes, a "counted" line and the
    # summaries of the windows it touches (2) per kind: 16 lines, not 200.
    times = sorted(float(re.match(r"t=([\d.]+)", text).group(1)) for text in messages)
    for start in times:
        in_window = [t for t in times if start <= t < start + LOG_WINDOW]
        assert len(in_window) <= 2 * (LOG_PER_WINDOW + 3), (start, len(in_window))
    # Changes to a stop stay warnings, also in the summaries.
    stale_summaries = [r for r in records if "more changes to STALE in" in r.getMessage()]
    assert all(r.levelno == logging.WARNING for r in stale_summaries)


def test_changes_a_second_apart_are_all_printed(caplog):
    """Below the limit nothing is held back: every change has its line."""
    system = SafetyFilter([0.1, 0.1, 0.2], 0.25, 60.0, update_period=UPDATE)
    context = system.CreateDefaultContext()
    system.GetInputPort("action").FixValue(context, [0.05, 0.0, 0.0])
    system.GetInputPort("wrist_wrench").FixValue(context, [0, 0, 0, 0, 0, -10.0])
    simulator = Simulator(system, context)
    with caplog.at_level(logging.INFO, logger="drake_phri.safety"):
        for k in range(8):
            system.GetInputPort("status_age").FixValue(context, [0.6 if k % 2 else 0.0])
            simulator.AdvanceTo(0.3 * (k + 1))
    messages = [r.getMessage() for r in caplog.records]
    assert sum("->" in text for text in messages) == 7, messages
    assert not any("not printed" in text for text in messages), messages
    assert system.log_limiter.suppressed == {}


def test_the_limiter_uses_the_clock_it_is_given_not_the_wall_clock(caplog):
    limiter = LogRateLimiter(logging.getLogger("drake_phri.safety"), per_window=2, window=1.0)
    with caplog.at_level(logging.INFO, logger="drake_phri.safety"):
        for i in range(10):
            limiter.log(0.01 * i, "changes to X", logging.INFO, "x %d", i)
        limiter.log(1.5, "changes to X", logging.INFO, "x late")  # a new window
    messages = [r.getMessage() for r in caplog.records]
    assert messages[:2] == ["x 0", "x 1"]
    assert "more changes to X until t=1.000" in messages[2]
    assert "8 more changes to X in [0.000, 1.000) s were not printed" in messages[3]
    assert messages[4] == "x late"
    assert len(messages) == 5
