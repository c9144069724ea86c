"""ROS 2 QoS profiles as rmw_zenoh writes them into liveliness tokens.

The token's QoS part is ``<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:
<lifespan s>,<ns>:<liveliness>,<lease s>,<ns>`` where every field equal to rmw_zenoh's own
default is left empty (rmw_zenoh_cpp liveliness_utils.cpp qos_to_keyexpr, defaults from qos.cpp:
reliable, volatile, keep last 42, infinite deadline/lifespan/lease, automatic liveliness). The
numbers are rmw/types.h's enums. A reader fills the empty fields with the same defaults, and the
graph re-encodes the profile it read to hash the entity's GID: the encoding must be canonical.
"""
from __future__ import annotations

from dataclasses import dataclass

RELIABLE, BEST_EFFORT = 1, 2                 # rmw_qos_reliability_policy_e
TRANSIENT_LOCAL, VOLATILE = 1, 2             # rmw_qos_durability_policy_e
KEEP_LAST, KEEP_ALL = 1, 2                   # rmw_qos_history_policy_e
AUTOMATIC, MANUAL_BY_TOPIC = 1, 3            # rmw_qos_liveliness_policy_e
INFINITE = (9223372036, 854775807)           # RMW_DURATION_INFINITE as (sec, nsec)


@dataclass(frozen=True)
class QoS:
    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 42
    deadline: tuple[int, int] = INFINITE
    lifespan: tuple[int, int] = INFINITE
    liveliness: int = AUTOMATIC
    lease: tuple[int, int] = INFINITE

    def keyexpr(self) -> str:
        """The token's QoS part, defaults left empty."""
        d = RMW_ZENOH_DEFAULT

        def field(value, default) -> str:
            return "" if value == default else str(value)

        def pair(value, default) -> str:
            return f"{field(value[0], default[0])},{field(value[1], default[1])}"

        return ":".join([
            field(self.reliability, d.reliability), field(self.durability, d.durability),
            f"{field(self.history, d.history)},{field(self.depth, d.depth)}",
            pair(self.deadline, d.deadline), pair(self.lifespan, d.lifespan),
            f"{field(self.liveliness, d.liveliness)},{pair(self.lease, d.lease)}"])

    @classmethod
    def from_keyexpr(cls, text: str) -> "QoS":
        """The profile a token's QoS part states; ValueError if it is not one."""
        parts = text.split(":")
        if len(parts) != 6:
            raise ValueError(f"QoS {text!r}: 6 ':'-separated groups expected")
        groups = [p.split(",") for p in parts[2:]]
        if [len(g) for g in groups] != [2, 2, 2, 3]:
            raise ValueError(f"QoS {text!r}: malformed history, deadline, lifespan or "
                             "liveliness group")
        d = RMW_ZENOH_DEFAULT

        def num(s: str, default: int) -> int:
            if s and not s.isdigit():
                raise ValueError(f"QoS {text!r}: {s!r} is not a number")
            return int(s) if s else default

        (history, depth), deadline, lifespan, (liveliness, lease_s, lease_ns) = groups
        return cls(num(parts[0], d.reliability), num(parts[1], d.durability),
                   num(history, d.history), num(depth, d.depth),
                   (num(deadline[0], d.deadline[0]), num(deadline[1], d.deadline[1])),
                   (num(lifespan[0], d.lifespan[0]), num(lifespan[1], d.lifespan[1])),
                   num(liveliness, d.liveliness),
                   (num(lease_s, d.lease[0]), num(lease_ns, d.lease[1])))


RMW_ZENOH_DEFAULT = QoS()
# rclcpp's default publisher and subscription profile (rmw_qos_profile_default): what controllers
# and `ros2 topic echo` use for commands
COMMANDS = QoS(depth=10)
# a latched topic, like map_server's map: a late subscriber asking for transient local gets the
# last plan from the publisher's cache
LATCHED = QoS(durability=TRANSIENT_LOCAL, depth=1)
# rclcpp's SensorDataQoS: best effort accepts reliable and best-effort publishers alike
SENSOR_DATA = QoS(reliability=BEST_EFFORT, depth=5)
