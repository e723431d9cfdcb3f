"""The one error type of :mod:`manetd.loc`."""

from __future__ import annotations


class LocInputError(ValueError):
    """Input handed to localization is malformed (scan shapes or angles, odometry
    values); the message names what was wrong. The filter is left unchanged."""
