"""Key files: one rule everywhere (owner root or the program's user, group manetd, mode
0640 at most), weak keys and symlinks refused with the fix in the error, and
``manetd keygen`` making a key the daemon's group can read."""

from __future__ import annotations

import grp
import os
import re
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from manetd.net.beacons import TeamKeyError, load_team_key

ROOT = Path(__file__).resolve().parents[2]
GOOD = bytes(range(7, 39))  # 32 distinct bytes, no text


@pytest.fixture
def keydir() -> Iterator[Path]:
    """A folder anyone may enter (pytest's own are 0700), as /etc/manetd is for its group."""
    d = Path(tempfile.mkdtemp(prefix="mnd-key-"))
    d.chmod(0o711)
    try:
        yield d
    finally:
        for p in d.iterdir():
            p.unlink()
        d.rmdir()


def _key(d: Path, content: bytes | str, mode: int = 0o640, name: str = "team.key") -> Path:
    p = d / name
    if isinstance(content, str):
        p.write_text(content)
    else:
        p.write_bytes(content)
    p.chmod(mode)
    return p


@pytest.mark.parametrize("mode", [0o640, 0o600, 0o440, 0o400], ids=oct)
def test_a_random_key_readable_by_owner_and_group_only_is_accepted(keydir: Path, mode: int) -> None:
    assert load_team_key(_key(keydir, GOOD.hex() + "\n", mode)) == GOOD
    assert load_team_key(_key(keydir, GOOD, mode, name="raw.key")) == GOOD  # head -c 32 /dev/urandom


@pytest.mark.parametrize("mode", [0o644, 0o666, 0o604, 0o641, 0o660, 0o670], ids=oct)
def test_a_key_other_users_can_read_or_change_is_refused_with_the_fix(keydir: Path, mode: int) -> None:
    p = _key(keydir, GOOD.hex(), mode)
    with pytest.raises(TeamKeyError) as err:
        load_team_key(p)
    text = str(err.value)
    assert str(p) in text and f"mode {mode:o}" in text
    assert f"chown root:manetd {p} && chmod 640 {p}" in text


WEAK = {
    "a 16-character password": b"password12345678",
    "an all-zero key (raw)": bytes(32),
    "an all-zero key (hex)": "00" * 32,
    "a repeated pattern": bytes([1, 2, 3, 4]) * 8,
    "hex of a passphrase": b"correct horse battery staple".hex(),
    "a long passphrase": b"this is our team's secret, keep it safe\n",
}


@pytest.mark.parametrize("content", WEAK.values(), ids=WEAK.keys())
def test_weak_keys_are_refused_with_the_fix(keydir: Path, content: bytes | str) -> None:
    p = _key(keydir, content)
    with pytest.raises(TeamKeyError) as err:
        load_team_key(p)
    assert str(p) in str(err.value) and f"manetd keygen --force {p}" in str(err.value)


@pytest.mark.parametrize("target", ["a good key", "/etc/shadow"])
def test_a_symlink_is_refused_whatever_it_points_to(keydir: Path, target: str) -> None:
    real = _key(keydir, GOOD.hex(), name="real.key") if target == "a good key" else Path(target)
    link = keydir / "team.key"
    link.symlink_to(real)
    with pytest.raises(TeamKeyError, match="symbolic link") as err:
        load_team_key(link)
    assert "manetd keygen" in str(err.value)


def test_a_key_owned_by_another_user_is_refused(keydir: Path) -> None:
    if os.geteuid() != 0:
        pytest.skip("needs root to give the file away")
    p = _key(keydir, GOOD.hex())
    os.chown(p, 65534, -1)  # nobody could rewrite the team's key
    with pytest.raises(TeamKeyError, match="owned by uid 65534"):
        load_team_key(p)


def _keygen(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "manetd.cli", "keygen", *args],
                          capture_output=True, text=True, timeout=60)


def _a_group() -> grp.struct_group:
    """An existing group other than root's (the machine has no manetd group, most likely)."""
    for name in ("manetd", "daemon", "nogroup", "users"):
        try:
            return grp.getgrnam(name)
        except KeyError:
            continue
    pytest.skip("no group to give the key to")


def test_keygen_makes_a_key_the_daemons_group_reads_and_refuses_to_overwrite(keydir: Path) -> None:
    group = _a_group()
    p = keydir / "team.key"
    made = _keygen(str(p), "--group", group.gr_name)
    assert made.returncode == 0, made.stderr
    st = p.stat()
    assert st.st_mode & 0o777 == 0o640 and st.st_gid == group.gr_gid and st.st_uid == os.geteuid()
    assert re.fullmatch(r"[0-9a-f]{64}\n", p.read_text())
    assert str(p) in made.stdout and "640" in made.stdout
    key = load_team_key(p)
    assert len(key) == 32
    # the hint works: a user of that group only (as the unit's User=manetd) reads it
    if os.geteuid() == 0:
        def as_member() -> None:
            os.setgroups([group.gr_gid])
            os.setgid(group.gr_gid)
            os.setuid(65534)

        child = subprocess.run(["cat", str(p)], capture_output=True, text=True, timeout=60,
                               preexec_fn=as_member, cwd="/")
        assert child.returncode == 0 and child.stdout.strip() == key.hex(), child.stderr
    again = _keygen(str(p), "--group", group.gr_name)
    assert again.returncode == 2 and "exists" in again.stderr and "--force" in again.stderr
    assert load_team_key(p) == key  # untouched
    forced = _keygen("--force", str(p), "--group", group.gr_name)
    assert forced.returncode == 0 and load_team_key(p) != key


def test_keygen_refuses_a_symlink_and_a_group_that_does_not_exist(keydir: Path) -> None:
    link = keydir / "team.key"
    link.symlink_to("/etc/shadow")
    before = Path("/etc/shadow").stat() if Path("/etc/shadow").exists() else None
    res = _keygen("--force", str(link))
    assert res.returncode == 2 and "symbolic link" in res.stderr
    if before is not None:
        assert Path("/etc/shadow").stat().st_mtime == before.st_mtime
    res = _keygen(str(keydir / "other.key"), "--group", "no-such-group-x")
    assert res.returncode == 2 and "no-such-group-x" in res.stderr and not (keydir / "other.key").exists()


def test_every_hint_in_the_repository_gives_the_same_rule() -> None:
    """README, configs, units, tmpfiles and the code's own messages: manetd keygen,
    root:manetd 0640; none says chmod 600 or openssl rand (a key by hand)."""
    texts = {p: p.read_text() for p in [ROOT / "README.md", *ROOT.glob("configs/*.yaml"),
                                        *ROOT.glob("systemd/*"), *ROOT.glob("manetd/**/*.py")]}
    for path, text in texts.items():
        for bad in ("chmod 600", "chmod 0600", "openssl rand"):
            assert bad not in text, f"{path.relative_to(ROOT)} says {bad!r}"
    tmpfiles = (ROOT / "systemd" / "manetd-tmpfiles.conf").read_text()
    keys = re.findall(r"^z\s+(\S+\.key)\s+(\S+)\s+(\S+)\s+(\S+)", tmpfiles, re.M)
    assert keys and all((mode, user, group) == ("0640", "root", "manetd") for _, mode, user, group in keys)
    for name in ("robot.yaml", "agent.yaml", "base.yaml"):
        assert "manetd keygen" in (ROOT / "configs" / name).read_text()
