"""QoS profiles in rosbag2's recorded form (metadata version 9) and rosbag2's rules for adapting them."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import yaml
from rclpy.duration import Duration
from rclpy.qos import (
    QoSDurabilityPolicy,
    QoSHistoryPolicy,
    QoSLivelinessPolicy,
    QoSProfile,
    QoSReliabilityPolicy,
)

from bag_tools.yaml_style import dump_yaml

DEFAULT_HISTORY_DEPTH = 10
"""rosbag2's default keep-last depth (``rmw_qos_profile_default.depth``)."""

_LOG = logging.getLogger(__name__)
_NS_PER_S = 1_000_000_000
# Values older recorders wrote for "infinite"; rosbag2 maps them to RMW_DURATION_INFINITE on reading.
_LEGACY_INFINITE = {(0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF), divmod(2**63 - 1, _NS_PER_S)}
_INFINITE_NS = 2**63 - 1


def _duration_to_dict(duration: Duration) -> dict[str, int]:
    sec, nsec = divmod(duration.nanoseconds, _NS_PER_S)
    return {"sec": sec, "nsec": nsec}


def _duration_from_dict(value: Any) -> Duration:
    if not isinstance(value, dict):
        return Duration()
    sec, nsec = int(value.get("sec", 0)), int(value.get("nsec", 0))
    if (sec, nsec) in _LEGACY_INFINITE:
        return Duration(nanoseconds=_INFINITE_NS)
    return Duration(nanoseconds=min(sec * _NS_PER_S + nsec, _INFINITE_NS))


def _policy_name(policy: Any) -> str:
    # rmw_qos_*_policy_to_str spells the enum names in lower case.
    return policy.name.lower()


def _policy_from(policy_type: Any, value: Any) -> Any:
    """A policy from its v9 string (``reliable``) or its pre-v9 integer value; UNKNOWN when unrecognised."""
    try:
        return policy_type(int(value)) if isinstance(value, int) else policy_type[str(value).upper()]
    except (KeyError, ValueError):
        return policy_type.UNKNOWN


def qos_to_dict(profile: QoSProfile) -> dict[str, Any]:
    """One profile as rosbag2 9 writes it (policy names as strings, durations as ``{sec, nsec}``)."""
    return {
        "history": _policy_name(profile.history),
        "depth": int(profile.depth),
        "reliability": _policy_name(profile.reliability),
        "durability": _policy_name(profile.durability),
        "deadline": _duration_to_dict(profile.deadline),
        "lifespan": _duration_to_dict(profile.lifespan),
        "liveliness": _policy_name(profile.liveliness),
        "liveliness_lease_duration": _duration_to_dict(profile.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def qos_from_dict(values: dict[str, Any]) -> QoSProfile:
    """Inverse of ``qos_to_dict``; also reads the integer policies of metadata versions 4 to 8."""
    history = _policy_from(QoSHistoryPolicy, values.get("history", "keep_last"))
    depth = int(values.get("depth", 0) or 0)
    if history in (QoSHistoryPolicy.UNKNOWN, QoSHistoryPolicy.SYSTEM_DEFAULT):
        # Remote endpoints do not advertise their history, so rmw reports it as unknown with depth 0.
        history, depth = QoSHistoryPolicy.KEEP_LAST, depth or DEFAULT_HISTORY_DEPTH
    return QoSProfile(
        history=history,
        depth=depth,
        reliability=_policy_from(QoSReliabilityPolicy, values.get("reliability", "reliable")),
        durability=_policy_from(QoSDurabilityPolicy, values.get("durability", "volatile")),
        deadline=_duration_from_dict(values.get("deadline")),
        lifespan=_duration_from_dict(values.get("lifespan")),
        liveliness=_policy_from(QoSLivelinessPolicy, values.get("liveliness", "automatic")),
        liveliness_lease_duration=_duration_from_dict(values.get("liveliness_lease_duration")),
        avoid_ros_namespace_conventions=bool(values.get("avoid_ros_namespace_conventions", False)),
    )


def dump_qos_profiles(profiles: Sequence[QoSProfile]) -> str:
    """The YAML string rosbag2 stores in the MCAP channel's ``offered_qos_profiles`` (``YAML::Dump`` style)."""
    if not profiles:
        return ""
    return dump_yaml([qos_to_dict(profile) for profile in profiles])


def parse_qos_profiles(value: str | list[Any] | None) -> list[QoSProfile]:
    """Profiles from a channel's YAML string or metadata.yaml's list (either form); [] when absent or unreadable."""
    if isinstance(value, str):
        try:
            value = yaml.safe_load(value) if value.strip() else []
        except yaml.YAMLError as error:
            _LOG.warning("ignoring unreadable offered_qos_profiles: %s", error)
            return []
    if not isinstance(value, list):
        return []
    return [qos_from_dict(item) for item in value if isinstance(item, dict)]


def adapt_request_to_offers(offers: Sequence[QoSProfile], depth: int = DEFAULT_HISTORY_DEPTH) -> QoSProfile:
    """A subscription profile compatible with every offer (rosbag2's ``adapt_request_to_offers``).

    Reliable only if every publisher is reliable, transient local only if every publisher is; history does not
    affect compatibility, so ``depth`` is free to absorb bursts.
    """
    profile = QoSProfile(
        depth=depth, reliability=QoSReliabilityPolicy.RELIABLE, durability=QoSDurabilityPolicy.VOLATILE
    )
    if not offers:
        return profile
    reliable = sum(offer.reliability == QoSReliabilityPolicy.RELIABLE for offer in offers)
    transient_local = sum(offer.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL for offer in offers)
    if reliable != len(offers):
        if reliable:
            _LOG.warning("some but not all publishers are reliable: subscribing best effort to reach all of them")
        profile.reliability = QoSReliabilityPolicy.BEST_EFFORT
    if transient_local == len(offers):
        profile.durability = QoSDurabilityPolicy.TRANSIENT_LOCAL
    elif transient_local:
        _LOG.warning(
            "some but not all publishers are transient local: subscribing volatile, latched messages "
            "published before recording started will not be recorded"
        )
    return profile


def adapt_offer_to_recorded_offers(profiles: Sequence[QoSProfile]) -> QoSProfile:
    """The profile to republish with (rosbag2's ``adapt_offer_to_recorded_offers``).

    The recorded profile when all recorded publishers agree on the policies that affect compatibility, with a
    keep-last history of the recorded depth (or the default depth when unknown); otherwise rosbag2's default.
    """
    default = QoSProfile(depth=DEFAULT_HISTORY_DEPTH)
    if not profiles:
        return default
    first = profiles[0]
    for other in profiles[1:]:
        if (other.reliability, other.durability, other.deadline, other.liveliness, other.liveliness_lease_duration) != (
            first.reliability,
            first.durability,
            first.deadline,
            first.liveliness,
            first.liveliness_lease_duration,
        ):
            _LOG.warning("recorded publishers offered different QoS profiles: republishing with the default profile")
            return default
    depth = max(profile.depth for profile in profiles) if first.history == QoSHistoryPolicy.KEEP_LAST else 0
    return QoSProfile(
        history=QoSHistoryPolicy.KEEP_LAST,
        depth=depth or DEFAULT_HISTORY_DEPTH,
        reliability=first.reliability,
        durability=first.durability,
        deadline=first.deadline,
        lifespan=first.lifespan,
        liveliness=first.liveliness,
        liveliness_lease_duration=first.liveliness_lease_duration,
        avoid_ros_namespace_conventions=first.avoid_ros_namespace_conventions,
    )
