"""``manetd keygen PATH``: make a key file that follows the key-file rule.

32 random bytes as hex, owner the caller (root), group ``manetd``, mode 0640
(:func:`manetd.keys.write_key`): the daemon's user reads it through its group and
nobody else can. Make the team key once per team and copy the same file to every
node; the telemetry key once, for the agent and the base only::

    manetd keygen /etc/manetd/team.key
    manetd keygen /etc/manetd/telemetry.key

An existing file is kept unless ``--force`` (every node then needs the new key); a
symbolic link is refused. Exit status 0, or 2 with the reason and the fix.
"""

from __future__ import annotations

import argparse
import sys

from manetd.keys import KEY_GROUP, KeyFileError, write_key


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("path", metavar="PATH", help="key file to make (e.g. /etc/manetd/team.key)")
    parser.add_argument("--group", default=KEY_GROUP,
                        help=f"group that may read it (default {KEY_GROUP}, the daemon's)")
    parser.add_argument("--force", action="store_true", help="replace an existing key file")


def run(args: argparse.Namespace) -> int:
    try:
        made = write_key(args.path, group=args.group, force=args.force)
    except KeyFileError as exc:
        print(f"manetd keygen: {exc}", file=sys.stderr)
        return 2
    print(f"manetd keygen: made {made}")
    return 0
