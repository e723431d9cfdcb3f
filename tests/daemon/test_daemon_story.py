"""The daemon tells its story: each change of role, path, neighbours, routes, help,
laser and drive logged once at INFO, rate-limited; a missing laser is no WARNING per
retry; library loggers stay at WARNING unless asked."""

from __future__ import annotations

import logging
import threading
from pathlib import Path

import pytest

from manetd.daemon.core import Daemon
from manetd.daemon.run_cli import setup_logging
from manetd.daemon.story import Story
from manetd.hw.urg import UrgDriver
from manetd.hw.urg_config import UrgConfig
from manetd.loglimit import LogLimits
from manetd.mission.messages import HelpAssign, HelpRelease, HelpRequest
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView

from .daemon_fakes import FakeDecision, FakeOutgoing, make_config, make_fakes

LOGGER = "manetd.test.story"
VIA_BASE = RouteView({"base": "base", "agent": "base"})


def _lines(caplog: pytest.LogCaptureFixture, level: int = logging.INFO) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == LOGGER and r.levelno >= level]


def _story(limits: LogLimits | None = None) -> Story:
    return Story("r1", "base", "agent", logging.getLogger(LOGGER), limits or LogLimits())


def _out(role: Role, on_path: bool = False, pred: str | None = None, succ: str | None = None,
         outbox: tuple[FakeOutgoing, ...] = ()) -> FakeDecision:
    return FakeDecision(0.0, 0.0, outbox, role, on_path, pred, succ)


def test_each_change_is_logged_once(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger=LOGGER)
    s = _story()
    t = 0.0
    for _ in range(20):  # the same state tick after tick: one line per thing first seen
        s.observe(t, _out(Role.OFF_PATH), VIA_BASE, "missing", True)
        t += 0.05
    assert _lines(caplog) == ["r1: role off_path", "r1: neighbours +base (now base)",
                              "r1: route to base: direct", "r1: route to agent: via base",
                              "r1: drive: wheels answering"]
    caplog.clear()
    via_r2 = RouteView({"base": "base", "agent": "r2", "r2": "r2"})
    for _ in range(20):
        s.observe(t, _out(Role.ON_PATH, True, "base", "r2"), via_r2, "fresh", True)
        t += 0.05
    assert _lines(caplog) == ["r1: role off_path -> on_path", "r1: joined the path: base < r1 < r2",
                              "r1: neighbours +r2 (now base r2)",
                              "r1: route to agent: via r2 (was via base)",
                              "r1: laser: scans coming in"]
    caplog.clear()
    for _ in range(5):
        s.observe(t, _out(Role.OFF_PATH), RouteView({"base": "base"}), "stale", False)
        t += 0.05
    assert _lines(caplog) == ["r1: role on_path -> off_path", "r1: left the path",
                              "r1: neighbours -r2 (now base)", "r1: route to agent lost",
                              "r1: laser stale: no fresh scan", "r1: drive: wheels not answering"]
    assert [r.levelname for r in caplog.records if "laser" in r.getMessage() or "drive" in
            r.getMessage()] == ["WARNING", "WARNING"]
    assert sum(s.held_back.values()) == 0


def test_a_flapping_role_is_rate_limited_and_the_log_ends_on_the_latest(
        caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger=LOGGER)
    s = _story(LogLimits(burst=3, window_s=10.0))
    roles = (Role.AGENT, Role.AGENT_WAITING)
    for k in range(200):  # the agent's wait/go flapping every tick for 10 s
        s.observe(k * 0.05, _out(roles[k % 2]), VIA_BASE)
    role_lines = [x for x in _lines(caplog) if "role" in x]
    assert role_lines == ["r1: role agent", "r1: role agent -> agent_waiting",
                          "r1: role agent_waiting -> agent"]
    assert s.held_back["role"] == 197
    s.observe(10.0, _out(Role.AGENT_WAITING), VIA_BASE)  # 10 s after the first line: room again
    last = [x for x in _lines(caplog) if "role" in x][-1]
    assert last == ("r1: role agent -> agent_waiting (197 changes of role held back by the "
                    "rate limit, this the latest)")
    assert s.lines["role"] == 4
    s.observe(10.05, _out(Role.AGENT_WAITING), VIA_BASE)
    assert s.lines["role"] == 4  # nothing held back any more, nothing changed


def test_help_is_told_once_per_request(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger=LOGGER)
    s = _story()
    req = HelpRequest("r1", 4, "r1", "agent", 10.0, 0.0, 1.0, 1)
    ask = (FakeOutgoing("r2", req), FakeOutgoing("r3", req))
    for k in range(10):  # the request goes to two robots, and is seen on several ticks
        s.observe(0.05 * k, _out(Role.ON_PATH, True, "base", "agent", ask), VIA_BASE)
    s.observe(1.0, _out(Role.ON_PATH, True, "base", "agent",
                        (FakeOutgoing("r3", HelpAssign("r1", 4, "r3", "r1", "agent", 10.0, 0.0)),)),
              VIA_BASE)
    s.observe(2.0, _out(Role.ON_PATH, True, "base", "agent",
                        (FakeOutgoing("r3", HelpRelease("r1", 4, "r3")),)), VIA_BASE)
    help_lines = [x for x in _lines(caplog) if "help" in x or "assigned" in x]
    assert help_lines == ["r1: asking for help with the link r1-agent (request 4)",
                          "r1: assigned r3 to the link r1-agent (request 4)",
                          "r1: released helper r3 (request 4)"]


async def test_the_daemon_logs_its_brains_changes(short_tmp: Path,
                                                   caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="manetd.daemon")
    cfg = make_config(short_tmp, control={"rate_hz": 50.0})
    f = make_fakes()
    decisions = [_out(Role.OFF_PATH)] * 5 + [_out(Role.ON_PATH, True, "base", "agent")] * 5
    original = f.decider.step

    def step(*args: object) -> FakeDecision:
        original(*args)  # type: ignore[arg-type]
        n = len(f.decider.times)
        return decisions[min(n, len(decisions)) - 1]

    f.decider.step = step  # type: ignore[method-assign]
    d = Daemon(cfg, f.parts(with_laser=False))
    await d.start()
    try:
        await f.decider.wait_steps(15)
    finally:
        await d.close()
    told = [r.getMessage() for r in caplog.records if r.name == "manetd.daemon"]
    for line in ("r1: role off_path", "r1: role off_path -> on_path",
                 "r1: joined the path: base < r1 < agent", "r1: route to base: direct",
                 "r1: drive: wheels answering"):
        assert told.count(line) == 1, (line, told)


def test_a_missing_laser_warns_once_then_at_ten_and_a_hundred_tries(
        caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger="manetd.hw.urg")
    tries = 0
    enough = threading.Event()

    def on_state(state: str) -> None:
        nonlocal tries
        if state == "connect_failed":
            tries += 1
            if tries >= 12:
                enough.set()

    drv = UrgDriver("/nonexistent/urg0", UrgConfig(backoff_initial_s=0.001, backoff_max_s=0.001))
    drv.start(lambda scan: None, on_state)
    try:
        assert enough.wait(20.0)
    finally:
        drv.stop()
    records = [r for r in caplog.records if r.name == "manetd.hw.urg"]
    warnings = [r.getMessage() for r in records if r.levelno == logging.WARNING]
    assert len(warnings) == 2, warnings
    assert warnings[0] == ("cannot open /nonexistent/urg0: No such file or directory (errno 2) "
                           "(retrying every 0.001 s at most)")
    assert warnings[0].count("/nonexistent/urg0") == 1
    assert "still not connected after 10 tries" in warnings[1]
    debug = [r for r in records if r.levelno == logging.DEBUG]
    assert len(debug) == tries - 2  # every other try: one line each, at DEBUG


def test_debug_leaves_the_libraries_at_warning_unless_asked() -> None:
    root, own = logging.getLogger(), logging.getLogger("manetd")
    saved = root.level, own.level
    try:
        setup_logging("debug")
        assert own.isEnabledFor(logging.DEBUG) and logging.getLogger("manetd.net").isEnabledFor(
            logging.DEBUG)
        assert not logging.getLogger("pyroute2").isEnabledFor(logging.INFO)
        assert logging.getLogger("pyroute2").isEnabledFor(logging.WARNING)
        setup_logging("debug", libs=True)
        assert logging.getLogger("pyroute2").isEnabledFor(logging.DEBUG)
        setup_logging("error")
        assert not logging.getLogger("pyroute2").isEnabledFor(logging.WARNING)
        assert not own.isEnabledFor(logging.WARNING)
    finally:
        root.setLevel(saved[0])
        own.setLevel(saved[1])


def test_changes_on_every_tick_cost_a_few_lines_per_window() -> None:
    """Every kind changing on each of 10 000 ticks (500 s): per kind at most the burst
    and one summary per 10 s window."""
    s = Story("r1", "base", "agent", logging.getLogger(LOGGER))
    views = (VIA_BASE, RouteView({"base": "r2", "r2": "r2", "agent": "r2"}))
    for k in range(10_000):
        s.observe(k * 0.05, _out(Role.OFF_PATH if k % 2 else Role.HELPER), views[k % 2],
                  "fresh" if k % 2 else "stale", bool(k % 2))
    windows = 500 / 10
    for kind in ("role", "neighbours", "routes", "laser", "drive"):
        assert 5 * windows <= s.lines[kind] <= 6 * (windows + 1), (kind, s.lines[kind])
        assert s.held_back[kind] > 9000
