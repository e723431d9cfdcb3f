"""``manetd run`` with ``localization.mode: ekf`` end to end: the fake Khepera's
encoders and the fake URG's scans on real ptys reach the daemon's EKF
(:class:`manetd.loc.wheelekf.WheelEkf`), which places the robot where the scans say."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from manetd.testing.daemon_harness import DaemonRehearsal


def test_the_daemons_ekf_corrects_its_pose_from_the_scans(tmp_path: Path) -> None:
    # the fake URG sees a square room 2 m from the sensor on every side (and a post);
    # the map puts that room 5 cm further along x than the odometry's start says
    start_x, start_y, shift = 2.0, 0.5, 0.05
    x0, x1, y0, y1 = start_x - 2.0 + shift, start_x + 2.0 + shift, start_y - 2.0, start_y + 2.0
    room = tmp_path / "room.yaml"
    room.write_text("name: room\nwalls:\n" + "".join(
        f"  - [{a}, {b}, {c}, {d}]\n" for a, b, c, d in
        [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]))
    r = DaemonRehearsal(overrides={"localization": {"mode": "ekf", "map": str(room)}})
    try:
        r.start()
        deadline = time.monotonic() + 20.0
        st = r.status()
        while time.monotonic() < deadline:
            loc = st["parts"]["localizer"]
            if loc["updates"] >= 20 and abs(st["pose"]["x_m"] - (start_x + shift)) < 0.01:
                break
            time.sleep(0.2)
            st = r.status()
    finally:
        r.close()
    loc = st["parts"]["localizer"]
    assert loc["mode"] == "ekf" and loc["updates"] >= 20 and loc["refused_scans"] == 0, loc
    # the scans moved the estimate onto the map's room; the robot stood still
    assert st["pose"]["x_m"] == pytest.approx(start_x + shift, abs=0.01), st["pose"]
    assert st["pose"]["y_m"] == pytest.approx(start_y, abs=0.01), st["pose"]
