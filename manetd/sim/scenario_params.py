"""The parameters a scenario (:mod:`manetd.sim.scenario`) sets for its Brains
(:func:`brain_section`, :func:`brain_params`: the simulator builds its Brains from
them, the testbed writes them into each daemon's configuration) and for the EKF
(:func:`loc_params`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from manetd.hw.obstacles import obstacle_range_problem
from manetd.loc.params import LocParams
from manetd.yamlconf import ConfigError, build
from manetd.yamlstrict import quote

if TYPE_CHECKING:
    from manetd.sim.scenario import Scenario


def brain_section(scn: Scenario) -> dict[str, Any]:
    """The Brain's parameters a scenario sets, as a ``brain:`` section (plain data):
    its ``brain:`` overrides, with ``r_max_m`` from the radio, ``v_max_mps`` from
    ``speed_mps`` and the link prior (``prior_wall_loss_db``: 0 for a disk, else the
    radio's; its path-loss exponent) unless overridden. The simulator builds its
    Brains from it (:func:`brain_params`), the testbed writes it into each daemon's
    configuration."""
    data = dict(scn.brain)
    data.setdefault("r_max_m", scn.radio.r_max_m)
    data.setdefault("v_max_mps", scn.speed_mps)
    # the Brain's link prior is the radio the scenario says: walls do not matter to a
    # disk; the others cost their wall loss under their path-loss exponent
    r = scn.radio
    data.setdefault("prior_wall_loss_db", 0.0 if r.model == "disk" else r.wall_loss_db)
    data.setdefault("prior_path_loss_exponent", r.path_loss_exponent)
    if r.model == "disk":  # no transitional region: a link measures good up to its break
        from manetd.mission.params import BrainParams

        data.setdefault("stretch_fraction", data.get("hold_fraction", BrainParams.hold_fraction))
    return data


def brain_params(scn: Scenario, source: str) -> Any:
    """The Brain's parameters (:class:`manetd.mission.params.BrainParams`) of
    :func:`brain_section` on top of the defaults."""
    from manetd.mission.params import BrainParams

    return build(BrainParams, brain_section(scn), source, "brain")


def loc_params(scn: Scenario, source: str) -> LocParams | None:
    """Build the EKF's parameters from ``localization:`` (None unless
    ``odometry.pose_source`` is ``ekf``; a ``localization:`` section without it is an
    error, it would be silently ignored)."""
    if scn.odometry.pose_source != "ekf":
        if scn.localization:
            raise ConfigError(source, "localization", "given but odometry.pose_source is "
                              f"{quote(scn.odometry.pose_source)}, so it would be ignored",
                              "set odometry.pose_source: ekf or remove localization")
        return None
    data = dict(scn.localization)
    odo = data.get("odometry", {})
    if isinstance(odo, dict):
        model: dict[str, Any] = {"wheel_frac": scn.odometry.wheel_noise}
        if scn.odometry.sigma_dist_1m_m > 0.0:
            model["sigma_dist_1m_m"] = scn.odometry.sigma_dist_1m_m
        data["odometry"] = {**model, **odo}
    return build(LocParams, data, source, "localization")


def checked_brain_params(scn: Scenario, source: str) -> Any:
    """:func:`brain_params`, and the laser's obstacle range checked against them."""
    params = brain_params(scn, source)
    problem = obstacle_range_problem(scn.laser.obstacle_range_m, params.wall_threshold_m)
    if problem is not None:
        raise ConfigError(source, "laser.obstacle_range_m", problem,
                          "set it to at least brain.wall_threshold_m")
    return params
