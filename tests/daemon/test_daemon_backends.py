"""One backend table (``manetd.daemon.backends``) decides both what a configuration
may name as ``hardware.*.backend`` and what the wiring builds: a backend added to it
is accepted and built with no other edit; a name it lacks is refused naming the
choices; a backend that cannot be imported is a configuration problem naming it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from manetd.daemon import backends
from manetd.daemon.config import DaemonConfig
from manetd.daemon.config_cli import check_files
from manetd.daemon.devices import KheperaWheels, UrgLaser
from manetd.daemon.wiring import build_parts
from manetd.yamlconf import ConfigError, build

from .daemon_fakes import config_data


class _Made:
    """A part a test backend built, and the configuration it was built from."""

    def __init__(self, cfg: DaemonConfig) -> None:
        self.cfg = cfg


def make_test_laser(cfg: DaemonConfig) -> Any:
    return _Made(cfg)


def make_test_wheels(cfg: DaemonConfig) -> Any:
    return _Made(cfg)


def _key(tmp: Path) -> str:
    key = tmp / "team.key"
    key.write_bytes(bytes(range(32)))
    key.chmod(0o600)
    return str(key)


def _cfg(tmp: Path, laser: str, base: str) -> DaemonConfig:
    data = config_data(tmp, beacons={"key_file": _key(tmp)},
                       hardware={"laser": {"backend": laser, "url": "/dev/null"},
                                 "base": {"backend": base, "url": "/dev/null", "state_file": ""}})
    return build(DaemonConfig, data, "test.yaml")


@pytest.fixture
def table(monkeypatch: pytest.MonkeyPatch) -> dict[str, dict[str, str]]:
    """The backend table, restored after the test."""
    copy: dict[str, dict[str, str]] = {kind: dict(names) for kind, names in backends.BACKENDS.items()}
    monkeypatch.setattr(backends, "BACKENDS", copy)
    return copy


def test_the_shipped_backends_are_built_as_the_devices(tmp_path: Path) -> None:
    parts = build_parts(_cfg(tmp_path, "urg", "khepera3"))
    assert isinstance(parts.laser, UrgLaser) and isinstance(parts.wheels, KheperaWheels)
    assert parts.obstacles is not None
    assert backends.backend_names("laser") == ("urg", "none")
    assert backends.backend_names("base") == ("khepera3", "none")


def test_a_name_the_table_lacks_is_refused_naming_the_choices(tmp_path: Path,
                                                             table: dict[str, dict[str, str]]) -> None:
    table["laser"]["sick"] = f"{__name__}:make_test_laser"
    with pytest.raises(ConfigError) as info:
        _cfg(tmp_path, "hokuyo", "khepera3")
    assert info.value.key == "hardware.laser.backend"
    assert info.value.problem == "'hokuyo' is not one of ['urg', 'sick', 'none']"
    with pytest.raises(ConfigError, match=r"is not one of \['khepera3', 'none'\]"):
        _cfg(tmp_path, "urg", "sick")  # a laser's name is no base's


def test_a_backend_added_to_the_table_is_accepted_and_built(tmp_path: Path,
                                                           table: dict[str, dict[str, str]]) -> None:
    table["laser"]["test-laser"] = f"{__name__}:make_test_laser"
    table["base"]["test-wheels"] = f"{__name__}:make_test_wheels"
    cfg = _cfg(tmp_path, "test-laser", "test-wheels")
    parts = build_parts(cfg)
    assert isinstance(parts.laser, _Made) and parts.laser.cfg is cfg
    assert isinstance(parts.wheels, _Made) and parts.wheels.cfg is cfg
    assert parts.obstacles is not None  # any laser feeds the obstacle memory


def test_no_device_builds_none(tmp_path: Path) -> None:
    parts = build_parts(_cfg(tmp_path, "none", "khepera3"))
    assert parts.laser is None and parts.obstacles is None


def test_a_backend_that_cannot_be_imported_is_a_problem_naming_it(tmp_path: Path,
                                                                  table: dict[str, dict[str, str]]) -> None:
    table["base"]["k9"] = "manetd.no_such_module:wheels"
    table["laser"]["broken"] = f"{__name__}:no_such_factory"
    cfg = _cfg(tmp_path, "urg", "k9")
    with pytest.raises(backends.BackendError, match=r"hardware\.base\.backend: 'k9' cannot be loaded"):
        build_parts(cfg)
    problem, _ = check_files(cfg)
    assert problem is not None and "'k9' cannot be loaded" in problem and "no_such_module" in problem
    with pytest.raises(backends.BackendError, match="names no factory"):
        build_parts(_cfg(tmp_path, "broken", "khepera3"))


def test_every_base_backend_registers_a_wheel_stop_that_loads() -> None:
    # stop-wheels (systemd's ExecStopPost=) must stop every robot the daemon can drive
    assert set(backends.WHEEL_STOPS) == set(backends.BACKENDS["base"])
    from manetd.hw.wheelstop import stop_wheels
    assert backends.load_wheel_stop("khepera3") is stop_wheels
    with pytest.raises(backends.BackendError, match=r"unknown backend 'roomba'.*known: khepera3"):
        backends.load_wheel_stop("roomba")
