"""What ships for deployment agrees with itself: the units in systemd/ parse, run the
commands where the README's install puts them, point at documentation it installs,
allow the serial devices a configuration may name, and send telemetry to the base the
configurations name; one laser device name; tools/testbed runs from a clone."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from manetd.daemon.config import load_config
from manetd.daemon.config_sections import LaserSection

from .conftest import require
from .unitfile import parse_unit as _parse

REPO = Path(__file__).resolve().parents[2]
SYSTEMD = REPO / "systemd"
UNITS = sorted(SYSTEMD.glob("*.service"))
README = (REPO / "README.md").read_text()
EXEC_KEYS = ("ExecStartPre", "ExecStart", "ExecStartPost", "ExecStop", "ExecStopPost", "ExecReload")


def _install_block() -> str:
    start = README.index("- **Install** (Debian 12)")
    return README[start:README.index("```\n", README.index("```sh", start) + 5)]


def _venv() -> str:
    m = re.search(r"python3 -m venv (\S+)", _install_block())
    assert m, "README's install does not make a venv"
    return m.group(1)


def _commands(unit: dict[str, dict[str, list[str]]]) -> list[str]:
    return [v.lstrip("-@+!:").split()[0] for k in EXEC_KEYS for v in unit["Service"].get(k, [])]


def test_the_template_unit_runs_the_instances_configuration() -> None:
    assert not (SYSTEMD / "manetd.service").exists()
    svc = _parse(SYSTEMD / "manetd@.service")["Service"]
    for key in ("ExecStartPre", "ExecStart", "ExecStopPost"):
        assert svc[key][-1].endswith("/etc/manetd/%i.yaml"), key
    for name in ("robot", "agent", "base"):  # manetd@NAME has a configuration to run
        assert (REPO / "configs" / f"{name}.yaml").exists()
        assert f"manetd@{name}" in _install_block()


@pytest.mark.parametrize("path", UNITS, ids=lambda p: p.name)
def test_unit_file_parses(tmp_path: Path, path: Path) -> None:
    unit = _parse(path)  # the structural check, with or without systemd-analyze
    assert {"Unit", "Service", "Install"} <= unit.keys()
    assert unit["Service"]["ExecStart"] and all(c.startswith("/") for c in _commands(unit))
    require(shutil.which("systemd-analyze") is not None, "systemd-analyze",
            f"Debian's systemd package, which tools/install-sysdeps installs as root; {path.name} "
            "passed the structural check only")
    # verify wants the binaries to exist: this venv's, in place of the install's
    bindir = Path(sys.executable).parent
    text = path.read_text().replace(_venv() + "/bin", str(bindir))
    name = path.name.replace("@.", "@robot.")  # verify takes an instance of a template
    (tmp_path / path.name).write_text(text)
    (tmp_path / name).write_text(text)
    p = subprocess.run(["systemd-analyze", "verify", str(tmp_path / name)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert name not in p.stderr, p.stderr  # no warning about our unit


@pytest.mark.parametrize("path", UNITS, ids=lambda p: p.name)
def test_units_run_the_commands_where_the_readme_installs_them(path: Path) -> None:
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    bindir = _venv() + "/bin/"
    for cmd in _commands(_parse(path)):
        assert cmd.startswith(bindir) and cmd[len(bindir):] in scripts, (path.name, cmd)


@pytest.mark.parametrize("path", UNITS, ids=lambda p: p.name)
def test_documentation_names_a_file_the_install_copies(path: Path) -> None:
    installed = re.findall(r"install\b[^\n]* README\.md (\S+)", _install_block())
    for doc in _parse(path)["Unit"].get("Documentation", []):
        for uri in doc.split():
            assert uri.startswith("file://") and uri[len("file://"):] in installed, (path.name, uri)


def _allowed(svc: dict[str, list[str]], device: str) -> bool:
    """Whether ``DeviceAllow=`` lets ``device`` (a /dev path) be opened read-write: named
    itself, or its driver's char-NAME (/proc/devices: the name without its number)."""
    rules = [v.split() for v in svc["DeviceAllow"]]
    driver = "char-" + re.sub(r"\d+$", "", Path(device).name)
    return any(r[0] in (device, driver) and "r" in r[1] and "w" in r[1] for r in rules)


def test_device_allow_covers_every_serial_device_a_configuration_may_name() -> None:
    svc = _parse(SYSTEMD / "manetd@.service")["Service"]
    assert svc["DevicePolicy"] == ["closed"]
    # the udev rule's /dev/urg is a symlink: the cgroup checks the node it points at,
    # a ttyACM<n> (the rule matches the URG's USB CDC ACM tty)
    rule = (SYSTEMD / "99-manetd-urg.rules").read_text()
    assert 'SUBSYSTEM=="tty"' in rule
    targets = {"/dev/urg": "/dev/ttyACM0"}
    named = {"/dev/ttyUSB0", "/dev/ttyACM0", "/dev/rfcomm0", "/dev/ttyS1"}
    named |= set(re.findall(r"/dev/(?:tty[A-Z]+\d+|rfcomm\d+|urg)\b", README))
    for name in ("robot", "agent", "base"):
        hw = load_config(REPO / "configs" / f"{name}.yaml").hardware
        named |= {d.url for d in (hw.laser, hw.base) if d.url.startswith("/dev/")}
    for dev in sorted(named):
        assert _allowed(svc, targets.get(dev, dev)), dev
    assert not _allowed(svc, "/dev/sda") and not _allowed(svc, "/dev/mem")


def test_telemetry_goes_to_the_base_the_configurations_name() -> None:
    env = dict(kv.split("=", 1) for v in _parse(SYSTEMD / "manet-telemetry.service")["Service"]["Environment"]
               for kv in v.split())
    host, _, port = env["TELEMETRY_BASE"].rpartition(":")
    for name in ("robot", "agent", "base"):
        team = load_config(REPO / "configs" / f"{name}.yaml").team
        assert team.roster[team.base] == host, name
    lossd = dict(kv.split("=", 1) for v in _parse(SYSTEMD / "manet-lossd.service")["Service"]["Environment"]
                 for kv in v.split())
    assert lossd["LOSSD_PORT"] == port
    for addr in re.findall(r"manet-telemetry (\S+):\d+", README):
        assert addr == host, addr


def test_one_laser_device_name_in_udev_rule_configs_and_readme() -> None:
    symlinks = re.findall(r'SYMLINK\+="([^"]+)"', (SYSTEMD / "99-manetd-urg.rules").read_text())
    assert len(symlinks) == 1
    laser = "/dev/" + symlinks[0]
    assert LaserSection().url == laser
    for name in ("robot", "agent"):
        assert load_config(REPO / "configs" / f"{name}.yaml").hardware.laser.url == laser, name
    rule = (SYSTEMD / "99-manetd-urg.rules").read_text()
    others = set(re.findall(r"(?<![\w/.-])/dev/urg\w*", README + rule))
    assert others == {laser}


SYSTEM_PYTHON = "/usr/bin/python3"


@pytest.mark.skipif(not Path(SYSTEM_PYTHON).exists(), reason="no system python3")
def test_tools_testbed_runs_from_a_clone_with_the_system_python(tmp_path: Path) -> None:
    # sudo tools/testbed runs /usr/bin/python3: no manetd, no dependencies installed
    if not (REPO / ".venv" / "bin" / "python").exists():
        pytest.skip("this checkout has no .venv (make builds it)")
    p = subprocess.run([SYSTEM_PYTHON, "-I", str(REPO / "tools" / "testbed"), "--help"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert "--cleanup" in p.stdout
    # a clone that has not run make: a message saying so, not a ModuleNotFoundError
    (tmp_path / "tools").mkdir()
    shutil.copy2(REPO / "tools" / "testbed", tmp_path / "tools" / "testbed")
    p = subprocess.run([SYSTEM_PYTHON, "-I", str(tmp_path / "tools" / "testbed"), "--help"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode != 0 and "run make first" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
