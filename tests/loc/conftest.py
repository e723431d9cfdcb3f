"""Fixtures of the localization tests."""

from __future__ import annotations

import pytest

from manetd.sim import lines_kernel, matching_kernel
from manetd.sim.jit import is_compiled


@pytest.fixture
def compiled_only() -> None:
    """Fail (not skip) a test of the simulator's compiled EKF kernels where numba is
    missing: the simulator's EKF would then extract and pair with numpy untested."""
    if not (is_compiled(lines_kernel._kernel) and is_compiled(matching_kernel._kernel)):
        pytest.fail("numba (the sim extra) is not installed: the simulator's EKF extracts and "
                    "pairs with numpy")
