"""All of the Brain's gains, thresholds, timeouts and rates in one typed object.

Loadable from YAML with ``manetd.yamlconf.build(BrainParams, data, source)``; every
numeric field carries its range in the field metadata, so a wrong value is reported
with the file, the key and the fix. SI units: m, s, m/s, 1/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from manetd.yamlconf import ConfigError

LinkAwareness = Literal["quality", "distance"]
"""What the Brain judges links by. ``quality`` (default): measured link quality
(:mod:`manetd.mission.linkquality`) and the known map (walls make a link count as
longer: :mod:`manetd.mission.linkprior`; relays stand where they see both ends), with
distance as the prior of links not measured yet. ``distance``: Euclidean distance
only, as in the seed paper (kept for comparisons)."""

OffPathPolicy = Literal["agent_link", "base_first_node", "between_first_hops"]
"""How an off-path robot stays ready (the seed paper's two policies, and a third for
hop-count routing; README "Mission protocol").

``base_first_node``: equal distance from the base and the first node of the path
(the on-path robot next to the base). ``between_first_hops``: equal distance from
its own first hop towards the base and its own first hop towards the agent.
``agent_link`` (default): equal distance from the agent and the agent's predecessor
(the link that grows, and the only one a hop-count route grows through) while it
hears the agent, else ``between_first_hops``. Free robots then wait where the next
relay is needed, and none lingers at the edge of the agent's range offering the
routing daemon a shorter but dying route.
"""


def _pos(doc: str, unit: str) -> dict[str, object]:
    return {"gt": 0.0, "unit": unit, "doc": doc}


def _quality(doc: str) -> dict[str, object]:
    """A link quality threshold, a share in (0, 1]."""
    return {"gt": 0.0, "le": 1.0, "doc": doc}


@dataclass(frozen=True)
class BrainParams:
    """Configuration of :class:`manetd.mission.brain.Brain` (units in the names)."""

    r_max_m: float = field(default=22.0, metadata=_pos("radio range the mission plans with", "m"))
    v_max_mps: float = field(default=0.2, metadata=_pos("point velocity saturation", "m/s"))
    beacon_period_s: float = field(default=0.1, metadata=_pos("period of own beacons", "s"))
    path_period_s: float = field(default=0.1, metadata=_pos("period of the agent's path messages", "s"))
    neighbour_timeout_s: float = field(
        default=1.0, metadata=_pos("a neighbour without a beacon for this long is gone", "s"))
    path_timeout_s: float = field(
        default=1.0, metadata=_pos("a robot without path messages for this long leaves the path", "s"))
    help_fraction: float = field(
        default=0.75, metadata={"gt": 0.0, "lt": 1.0,
                                "doc": "a link longer than help_fraction * r_max_m asks for help"})
    hold_fraction: float = field(
        default=0.85, metadata={"gt": 0.0, "lt": 1.0,
                                "doc": "a relay keeps its link to its predecessor below this * r_max_m; "
                                       "the agent waits there unless a relay is ready in between "
                                       "(a link measured lq_stretch or better: stretch_fraction)"})
    relay_ready_s: float = field(
        default=5.0, metadata=_pos("a robot this long within help_release_fraction * r_max_m of both "
                                   "ends of the agent's stretched link lets the agent go on", "s"))
    lq_stretch: float = field(
        default=0.9, metadata=_quality(
            "with link_awareness quality, a link measured at this quality or better holds at "
            "stretch_fraction * r_max_m instead of hold_fraction * r_max_m (the distance is "
            "only the prior where the link is not measured good)"))
    stretch_fraction: float = field(
        default=1.0, metadata={"gt": 0.0, "unit": "r_max_m",
                               "doc": "the hold of a link measured at lq_stretch or better (at least "
                                      "hold_fraction; equal to it: never stretch, as a disk radio "
                                      "gives no warning of the break)"})
    relay_ready_grace_s: float = field(
        default=2.0, metadata={"ge": 0.0, "unit": "s",
                               "doc": "with link_awareness quality, a relay that stops being ready "
                                      "for less than this keeps its "
                                      "ready time (a link measured about lq_ready flickers across it "
                                      "from beacon to beacon)"})
    agent_wait_timeout_s: float = field(
        default=180.0, metadata=_pos("the agent waits at most this long at the hold for a relay, then "
                                     "ends its outbound leg and comes back (no_relay)", "s"))
    agent_outbound_limit_s: float = field(
        default=0.0, metadata={"ge": 0.0, "le": 1.0e6, "unit": "s",
                               "doc": "the agent ends its outbound leg (time_limit) this long after its "
                                      "first step, so that the way back fits the mission's time (a "
                                      "battery's, a run's); 0: no limit"})
    agent_max_link_losses: int = field(
        default=3, metadata={"gt": 0, "doc": "the agent's outbound leg ends (link_lost) when it has "
                                             "lost its route to the base this many times"})
    help_release_fraction: float = field(
        default=0.6, metadata={"gt": 0.0, "lt": 1.0,
                               "doc": "help is released when both links are below this * r_max_m"})
    help_offer_window_s: float = field(
        default=0.3, metadata=_pos("time a requester collects offers before it assigns", "s"))
    help_retry_s: float = field(
        default=1.0, metadata=_pos("pause before a new request when no one offered", "s"))
    weak_link_memory_s: float = field(
        default=60.0, metadata=_pos("a link to the agent that broke this recently asks for help", "s"))
    help_confirm_s: float = field(
        default=1.0, metadata=_pos("an assign whose helper still beacons as free after this is dropped", "s"))
    help_timeout_s: float = field(
        default=60.0, metadata=_pos("an assignment ends by itself after this long", "s"))
    agent_reconnect_timeout_s: float = field(
        default=5.0, metadata=_pos("a halted agent turns back after this long", "s"))
    lost_timeout_s: float = field(
        default=30.0, metadata=_pos("an off-path robot stops seeking a lost predecessor after this", "s"))
    waypoint_tolerance_m: float = field(
        default=0.3, metadata=_pos("a waypoint or position counts as reached within this", "m"))
    equal_distance_gain_per_s: float = field(
        default=0.5, metadata=_pos("gain of the equal distance task", "1/s"))
    line_gain_per_s: float = field(
        default=0.5, metadata=_pos("gain of the stay-on-the-line (midpoint) task", "1/s"))
    goal_gain_per_s: float = field(
        default=0.5, metadata=_pos("gain of the move-to-goal task", "1/s"))
    avoid_gain_per_s: float = field(
        default=2.0, metadata=_pos("gain of obstacle and collision avoidance", "1/s"))
    wall_threshold_m: float = field(
        default=0.5, metadata=_pos("obstacle avoidance is active closer than this", "m"))
    wall_d_safe_m: float = field(
        default=0.3, metadata=_pos("distance kept from laser obstacles", "m"))
    robot_threshold_m: float = field(
        default=0.8, metadata=_pos("collision avoidance is active closer than this", "m"))
    robot_d_safe_m: float = field(
        default=0.5, metadata=_pos("distance kept from other robots' centres", "m"))
    stuck_speed_fraction: float = field(
        default=0.1, metadata={"gt": 0.0, "lt": 1.0,
                               "doc": "held still: avoidance on and speed below this * v_max_mps"})
    stuck_time_s: float = field(
        default=3.0, metadata=_pos("held still this long, far from its target: step aside", "s"))
    bypass_time_s: float = field(
        default=3.0, metadata=_pos("how long a node steps aside, away from the closest obstacle", "s"))
    link_awareness: LinkAwareness = "quality"
    lq_help: float = field(
        default=0.7, metadata=_quality(
            "a link whose measured quality (d_f * d_r of beacons) is below "
            "this asks for help, whatever its length"))
    lq_hold: float = field(
        default=0.5, metadata=_quality(
            "below this measured quality the agent waits and a relay closes "
            "up on its predecessor (the routing daemon's ETX of such a link, "
            "above 2, prefers any two good hops)"))
    lq_ready: float = field(
        default=0.7, metadata=_quality(
            "a robot is a ready relay with both its links (to the agent, "
            "and its report of the predecessor's beacons squared) at least this"))
    lq_release: float = field(
        default=0.85, metadata=_quality(
            "help is released only once the link's measured quality is back "
            "above this (and its length below the release distance)"))
    prior_wall_loss_db: float = field(
        default=6.0, metadata={"ge": 0.0, "le": 60.0, "unit": "dB",
                               "doc": "attenuation assumed per wall the map puts across a link"})
    prior_path_loss_exponent: float = field(
        default=3.0, metadata={"gt": 0.0, "le": 8.0, "doc": "log-distance exponent assumed for it"})
    relay_corner_offset_m: float = field(
        default=1.0, metadata=_pos("a relay turning a corner stands this far from its wall end", "m"))
    relay_wall_clearance_m: float = field(
        default=0.6, metadata=_pos("a relay point off the midpoint of its link stands at least this "
                                   "far from every wall", "m"))
    relay_los_margin_m: float = field(
        default=1.0, metadata=_pos("a relay stands a little off its link's midpoint (up to 30 % of "
                                   "the link's length) so that its lines of sight to both ends pass "
                                   "this far from any corner's wall end", "m"))
    relay_sight_guard_m: float = field(
        default=0.3, metadata=_pos("a relay holds still rather than move its line of sight to its "
                                   "predecessor or successor closer than this to a corner", "m"))
    sight_guard_lookahead_s: float = field(
        default=1.0, metadata=_pos("how far ahead (at its current velocity) that guard looks", "s"))
    handover_pause_s: float = field(
        default=10.0, metadata=_pos("an agent going on past a ready relay stops this long at most "
                                    "where its link is measured below lq_hold, so that the routing "
                                    "daemon moves the route to the relay before the link breaks", "s"))
    ready_midpoint_slack_m: float = field(
        default=1.0, metadata=_pos("on an agent's link longer than twice the ready reach, a robot with "
                                   "both links measured at least lq_ready within this of half the "
                                   "link's length from each end is a ready relay (no robot is within "
                                   "the reach of both ends there)", "m"))
    lq_path_hold: float = field(
        default=0.5, metadata=_quality(
            "the agent also waits while a link farther up its path measures below this "
            "(the predecessor's beacon, Beacon.route_lq): going on would stretch it"))
    agent_backoff_lq: float = field(
        default=0.35, metadata=_quality(
            "a waiting agent whose link to its predecessor, or a link farther up its "
            "path, measures below this backs towards the predecessor (1 m closer than "
            "now) until it measures this or better"))
    relay_balance_gain: float = field(
        default=0.5, metadata={"ge": 0.0, "le": 5.0,
                               "doc": "with link_awareness quality, an on-path relay whose two links are "
                                      "both measured stands off the bisector, towards the weaker link's "
                                      "end, by this share of the link per unit of quality difference "
                                      "(0: equal distances whatever the links measure)"})
    relay_balance_max: float = field(
        default=0.2, metadata={"ge": 0.0, "le": 0.45,
                               "doc": "bound on that shift, as a share of the distance between the ends"})
    cut_off_reach_fraction: float = field(
        default=0.5, metadata={"gt": 0.0, "le": 1.0,
                               "doc": "with link_awareness quality, a robot cut off from the base closes "
                                      "up to this * help_fraction * r_max_m of its last first hop (a "
                                      "link lost in a shadow can be lost at any length)"})
    wait_lookahead_m: float = field(
        default=1.0, metadata=_pos("the agent judges its link also this far ahead on its way: it stops "
                                   "before a corner hides its predecessor, not after", "m"))
    agent_sight_offset_m: float = field(
        default=1.5, metadata={"ge": 0.0, "unit": "m",
                               "doc": "with link_awareness quality and a map, the agent steps up to this "
                                      "far aside from its way to keep its first hop in sight round a "
                                      "corner (the link then fades with distance and ETX hands it over, "
                                      "where a wall would cut it at once); 0: never"})
    off_path_short_link_m: float = field(
        default=3.0, metadata=_pos("with off_path_policy agent_link, an agent's link shorter than this "
                                   "needs no relay and its middle is in the agent's way: off-path "
                                   "robots take the next link up the chain", "m"))
    off_path_policy: OffPathPolicy = "agent_link"
    lq_window: int = field(
        default=32, metadata={"gt": 0, "le": 64, "unit": "beacons",
                              "doc": "a link's delivery ratios cover this many beacon periods "
                                     "(3.2 s at the default period)"})
    lq_min_beacons: int = field(
        default=5, metadata={"gt": 0, "unit": "beacons",
                             "doc": "a link is measured once this many of its beacons were heard; "
                                    "before that distance is the only prior"})
    lq_reports_per_beacon: int = field(
        default=8, metadata={"gt": 0, "le": 32, "unit": "neighbours",
                             "doc": "link figures in one beacon; more neighbours are reported in turns"})
    max_known_nodes: int = field(
        default=256, metadata={"gt": 0, "doc": "bound on remembered nodes (hostile senders)"})
    max_path_hops: int = field(
        default=64, metadata={"gt": 0, "doc": "longer path messages are dropped"})
    max_coordinate_m: float = field(
        default=1.0e6, metadata=_pos("positions farther from the origin are rejected as bad", "m"))

    def hold_m(self, quality: float | None, margin: float = 0.0) -> float:
        """The hold (m, effective distance) of a link measured at ``quality`` (None:
        not measured): ``stretch_fraction * r_max_m`` at ``lq_stretch + margin`` or
        better, else ``hold_fraction * r_max_m``."""
        if quality is not None and quality >= self.lq_stretch + margin:
            return self.stretch_fraction * self.r_max_m
        return self.hold_fraction * self.r_max_m

    def validate(self) -> None:
        """Cross-field checks; raise :class:`ConfigError` naming the key."""
        if self.help_release_fraction >= self.help_fraction:
            raise ConfigError("BrainParams", "help_release_fraction",
                              f"must be below help_fraction ({self.help_fraction}), "
                              f"got {self.help_release_fraction}",
                              "lower help_release_fraction or raise help_fraction")
        if self.hold_fraction <= self.help_fraction:
            raise ConfigError("BrainParams", "hold_fraction",
                              f"must be above help_fraction ({self.help_fraction}), got "
                              f"{self.hold_fraction}: help must be asked before the chain holds",
                              "raise hold_fraction or lower help_fraction")
        if self.stretch_fraction < self.hold_fraction:
            raise ConfigError("BrainParams", "stretch_fraction",
                              f"must be at least hold_fraction ({self.hold_fraction}), got "
                              f"{self.stretch_fraction}", "raise stretch_fraction")
        if self.lq_min_beacons > self.lq_window:
            raise ConfigError("BrainParams", "lq_min_beacons",
                              f"must be at most lq_window ({self.lq_window}), got {self.lq_min_beacons}",
                              "lower lq_min_beacons or raise lq_window")
        if self.agent_backoff_lq > self.lq_hold:
            raise ConfigError("BrainParams", "agent_backoff_lq",
                              f"must be at most lq_hold ({self.lq_hold}), got {self.agent_backoff_lq}",
                              "the agent waits below lq_hold and backs off below agent_backoff_lq")
        if not self.lq_hold < self.lq_help <= self.lq_release:
            raise ConfigError("BrainParams", "lq_help",
                              f"need lq_hold ({self.lq_hold}) < lq_help ({self.lq_help}) <= "
                              f"lq_release ({self.lq_release})", "help before the hold, release above help")
        if self.wall_d_safe_m >= self.wall_threshold_m:
            raise ConfigError("BrainParams", "wall_d_safe_m",
                              f"must be below wall_threshold_m ({self.wall_threshold_m})",
                              "lower wall_d_safe_m")
        if self.robot_d_safe_m >= self.robot_threshold_m:
            raise ConfigError("BrainParams", "robot_d_safe_m",
                              f"must be below robot_threshold_m ({self.robot_threshold_m})",
                              "lower robot_d_safe_m")
