"""The ``recording:`` section of a node's configuration: where and how much
:class:`manetd.recording.files.RecordingFiles` writes (the daemon's configuration,
:class:`manetd.daemon.config.DaemonConfig`, holds one)."""

from __future__ import annotations

from dataclasses import dataclass, field

from manetd.yamlconf import ConfigError

DEFAULT_RECORDING_DIR = "/var/lib/manetd/recordings"
"""Recordings (the unit's StateDirectory, /var/lib/manetd, kept across restarts and reboots)."""


@dataclass(frozen=True)
class RecordingSection:
    """What ``manetd run`` records of its own state (:mod:`manetd.recording`).

    ``enabled``: record (default). ``dir``: the folder of the MCAP files (made if
    missing). A file is closed and the next one begun (rotation) when it reaches
    ``max_file_bytes`` or ``max_file_s`` (s); the oldest of this node's files are
    deleted while all of them take more than ``max_total_bytes``; recording stops,
    with an error logged, while the file system has less than ``min_free_bytes`` free
    (it resumes in a new file when space comes back). Data reach the file every
    ``flush_interval_s`` (s): a SIGKILL loses at most that much. Decimated laser
    scans: one every ``scan_period_s`` (s), every ``scan_beam_step``-th beam; the
    link table every ``links_period_s`` (s). The control loop never waits for the
    file: ``queue_max`` records wait for the writer thread, more are dropped and
    counted.
    """

    enabled: bool = True
    dir: str = DEFAULT_RECORDING_DIR
    max_file_bytes: int = field(default=64 << 20, metadata={"ge": 1 << 16, "le": 1 << 40,
                                                            "doc": "bytes per file before rotation"})
    # the MCAP writer keeps an index entry per chunk (~650 B, two a second) until the
    # file ends: 10 min bound that memory to ~0.8 MB
    max_file_s: float = field(default=600.0, metadata={"gt": 0.0, "le": 86400.0, "unit": "s",
                                                        "doc": "a file's span before rotation"})
    max_total_bytes: int = field(default=2 << 30, metadata={"ge": 1 << 16, "le": 1 << 50,
                                                            "doc": "this node's files together"})
    min_free_bytes: int = field(default=256 << 20, metadata={"ge": 0, "le": 1 << 50,
                                                             "doc": "free space kept on the file system"})
    flush_interval_s: float = field(default=0.5, metadata={"gt": 0.0, "le": 1.0, "unit": "s",
                                                           "doc": "data lost to a SIGKILL at most"})
    scan_period_s: float = field(default=1.0, metadata={"ge": 0.0, "le": 3600.0, "unit": "s",
                                                        "doc": "one scan recorded per period (0: each)"})
    scan_beam_step: int = field(default=4, metadata={"ge": 1, "le": 1024,
                                                     "doc": "every n-th beam of a recorded scan"})
    links_period_s: float = field(default=0.5, metadata={"gt": 0.0, "le": 3600.0, "unit": "s",
                                                         "doc": "period of the link table records"})
    queue_max: int = field(default=256, metadata={"ge": 1, "le": 1 << 20,
                                                  "doc": "records waiting for the writer thread"})

    def validate(self) -> None:
        if self.enabled and not self.dir:
            raise ConfigError("", "dir", "is empty with enabled: true",
                              f"name a folder (e.g. {DEFAULT_RECORDING_DIR}) or set enabled: false")
        if self.max_file_bytes > self.max_total_bytes:
            raise ConfigError("", "max_file_bytes",
                              f"{self.max_file_bytes} is more than max_total_bytes {self.max_total_bytes}",
                              "make max_total_bytes at least one file")
