"""The systemd unit (the template manetd@.service): hardened as the issue asks."""

from __future__ import annotations

from pathlib import Path

from .unitfile import parse_unit

SYSTEMD = Path(__file__).resolve().parents[2] / "systemd"
UNIT = SYSTEMD / "manetd@.service"


def _unit() -> dict[str, dict[str, list[str]]]:
    """Sections -> key -> values (a key may repeat)."""
    return parse_unit(UNIT)


# systemd-analyze verify of every unit: tests/daemon/test_deploy_files.py


def test_unit_is_notify_watchdog_restart_and_hardened() -> None:
    u = _unit()
    svc = u["Service"]
    one = {k: v[-1] for k, v in svc.items()}
    assert one["Type"] == "notify" and one["NotifyAccess"] == "main"
    assert one["WatchdogSec"].endswith("s") and float(one["WatchdogSec"][:-1]) > 0
    assert one["Restart"] == "on-failure"
    assert one["CapabilityBoundingSet"] == "" and one["AmbientCapabilities"] == ""
    assert one["NoNewPrivileges"] == "yes" and one["ProtectSystem"] == "strict"
    assert one["RuntimeDirectory"] == "manetd"
    # the recordings live in the StateDirectory (kept across restarts and reboots)
    from manetd.daemon.config import load_config
    from manetd.recording.section import DEFAULT_RECORDING_DIR

    assert Path(DEFAULT_RECORDING_DIR).parent == Path("/var/lib") / one["StateDirectory"]
    for name in ("robot", "agent", "base"):
        cfg = load_config(Path(__file__).resolve().parents[2] / "configs" / f"{name}.yaml")
        assert cfg.recording.enabled and cfg.recording.dir == DEFAULT_RECORDING_DIR, name
    assert one["SupplementaryGroups"] == "dialout"
    assert set(one["RestrictAddressFamilies"].split()) == {"AF_UNIX", "AF_INET", "AF_INET6", "AF_NETLINK"}
    assert one["DevicePolicy"] == "closed"
    allowed = [v.split()[0] for v in svc["DeviceAllow"]]
    assert "char-ttyACM" in allowed and "char-ttyS" in allowed  # the URG, the Khepera III
    assert "PrivateNetwork" not in svc and "PrivateDevices" not in svc
    assert one["ExecStart"].endswith("run --config /etc/manetd/%i.yaml")  # manetd@robot: robot.yaml
    after = u["Unit"]["After"][-1].split()
    assert "olsrd.service" in after and "babeld.service" in after
    # the status socket lives in the RuntimeDirectory the unit creates
    robot = Path(__file__).resolve().parents[2] / "configs" / "robot.yaml"
    assert "/run/manetd/status.sock" in robot.read_text()


def test_unit_stops_the_wheels_after_any_end_and_keeps_the_pose_across_restarts() -> None:
    from manetd.daemon.config import load_config
    from manetd.daemon.config_sections import DEFAULT_STATE_FILE

    svc = _unit()["Service"]
    one = {k: v[-1] for k, v in svc.items()}
    # ExecStopPost= runs after every end of the daemon (SIGKILL and crashes too): the
    # wheels get zero speed on the port of the configuration ExecStart runs with
    config = one["ExecStart"].split("--config", 1)[1].strip()
    assert one["ExecStopPost"] == f"-/opt/manetd/venv/bin/manetd stop-wheels --config {config}"
    # the state file lives in the RuntimeDirectory, kept when the service restarts
    assert one["RuntimeDirectoryPreserve"] == "restart"
    assert Path(DEFAULT_STATE_FILE).parent == Path("/run") / one["RuntimeDirectory"]
    robot = load_config(Path(__file__).resolve().parents[2] / "configs" / "robot.yaml")
    assert robot.hardware.base.state_file == DEFAULT_STATE_FILE


def test_udev_rule_and_tmpfiles_name_what_the_configs_use() -> None:
    rule = (SYSTEMD / "99-manetd-urg.rules").read_text()
    assert 'ATTRS{idVendor}=="15d1"' in rule and 'SYMLINK+="urg"' in rule
    tmp = (SYSTEMD / "manetd-tmpfiles.conf").read_text()
    assert "/etc/manetd/team.key 0640 root manetd" in tmp
    sysusers = (SYSTEMD / "manetd-sysusers.conf").read_text().split("\n")
    assert "m manetd dialout" in sysusers
