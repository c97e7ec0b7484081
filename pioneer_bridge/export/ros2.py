"""One control cycle as ROS 2 messages: the pure core of ``pioneer-bridge export --ros2``.

Units and frames follow REP 103 (metres, radians, x forward, y left, counter-clockwise positive)
and REP 105 (``odom`` -> ``base_link``). The ``odom`` frame is the world file's frame, in which
the daemon's dead reckoning starts at the world's start pose; it drifts as odometry does and no
``map`` frame is written (the daemon does not localise). Every message of a cycle is stamped
with the MCAP log time of that cycle (host wall clock when its SIP arrived).

Per cycle (`CycleConverter.convert`):

- ``/odom`` nav_msgs/msg/Odometry: pose from ``x_mm, y_mm, th_deg`` (quaternion from the yaw),
  twist in ``base_link`` from the measured ``v_mm_s, w_deg_s``. Covariances are all zero: the
  log carries none, and zero is the "not given" of the message.
- ``/tf`` tf2_msgs/msg/TFMessage: the same pose as the transform ``odom`` -> ``base_link``.
- ``/cmd_vel`` geometry_msgs/msg/TwistStamped: the commands sent, ``cmd_vel_mm_s`` and
  ``cmd_rvel_deg_s``, in ``base_link``.
- ``/sonar_N`` sensor_msgs/msg/Range, frame ``sonar_N``, one topic per transducer (ROS 2 names
  may not have a part that starts with a digit, so not ``/sonar/0``). A reading is written in
  the cycle whose SIP brought it: a SIP carries only the readings completed since the previous
  SIP (docs/p2os.md §6.3), and the daemon stamps each with its SIP's arrival (those of SIPs
  that a newer one overtook, when it fell behind, with the newer one's), so its
  ``sonar_age_ms`` is 0 in that cycle and at least one cycle period afterwards. A reading
  counts as new when its age is under half the time since the previous cycle (the midpoint of
  the two cases, which leaves room for clock rounding). In the first cycle, or when a log has no
  per-sonar ages, every known reading is written every cycle. ``range`` is the logged reading;
  ``min_range``/``max_range`` are a Pioneer sonar's (0.1 m and 5 m: MobileSim's sonar model and
  ARIA's ArSonarDevice), so ROS tools discard what lies outside them as the message defines.
- ``/battery`` sensor_msgs/msg/BatteryState, only in cycles whose ``battery_v`` is a number (a
  log without the field has no ``/battery`` topic at all). ``percentage`` is
  ``state_of_charge_pct`` / 100 where the robot reports it, else NaN, the message's "unknown";
  so are the other unmeasured quantities.

A field that is absent or null is unknown: a cycle without a pose has no ``/odom`` or ``/tf``,
one without commands no ``/cmd_vel``. A field of the wrong type is a `CycleFieldError`.

`static_transforms` gives the ``/tf_static`` message ``base_link`` -> ``sonar_N`` for a robot
model, from the sonar poses of `protocol.robots` (height unknown, so z = 0).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from rosbags.typesys import Stores
from rosbags.typesys.stores import ros2_jazzy as jazzy

#: The ROS 2 distribution whose message definitions the bag carries (its newest LTS).
TYPE_STORE = Stores.ROS2_JAZZY

Time = jazzy.builtin_interfaces__msg__Time
Point = jazzy.geometry_msgs__msg__Point
Pose = jazzy.geometry_msgs__msg__Pose
PoseWithCovariance = jazzy.geometry_msgs__msg__PoseWithCovariance
Quaternion = jazzy.geometry_msgs__msg__Quaternion
Transform = jazzy.geometry_msgs__msg__Transform
TransformStamped = jazzy.geometry_msgs__msg__TransformStamped
Twist = jazzy.geometry_msgs__msg__Twist
TwistStamped = jazzy.geometry_msgs__msg__TwistStamped
TwistWithCovariance = jazzy.geometry_msgs__msg__TwistWithCovariance
Vector3 = jazzy.geometry_msgs__msg__Vector3
Odometry = jazzy.nav_msgs__msg__Odometry
BatteryState = jazzy.sensor_msgs__msg__BatteryState
Range = jazzy.sensor_msgs__msg__Range
Header = jazzy.std_msgs__msg__Header
TFMessage = jazzy.tf2_msgs__msg__TFMessage

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
ODOM_TOPIC = "/odom"
TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
CMD_VEL_TOPIC = "/cmd_vel"
BATTERY_TOPIC = "/battery"

ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
RANGE = "sensor_msgs/msg/Range"
BATTERY_STATE = "sensor_msgs/msg/BatteryState"

MM_PER_M = 1000.0
FLOAT32_MAX = float(np.finfo(np.float32).max)
# A Pioneer sonar (Polaroid transducer): MobileSim's sonar model, 0.1 to 5 m over a 30 degree
# cone; ARIA's ArSonarDevice drops readings beyond 5000 mm (docs/p2os.md §6.3).
SONAR_FIELD_OF_VIEW_RAD = math.radians(30.0)
SONAR_MIN_RANGE_M = 0.1
SONAR_MAX_RANGE_M = 5.0


class CycleFieldError(ValueError):
    """A field of a cycle has the wrong type (the message names the field)."""


@dataclass(frozen=True, slots=True)
class Ros2Message:
    """A message ready to serialise: its topic, its type name and the typed message."""

    topic: str
    msgtype: str
    message: Any


def sonar_topic(index: int) -> str:
    """The topic of sonar ``index`` (0-based, ARIA's numbering)."""
    return f"/sonar_{index}"


def sonar_frame(index: int) -> str:
    """The frame of sonar ``index``."""
    return f"sonar_{index}"


def stamp(log_time_ns: int) -> Time:
    """``builtin_interfaces/Time`` of a log time in nanoseconds since the epoch."""
    sec, nanosec = divmod(log_time_ns, 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def yaw_quaternion(yaw_rad: float) -> Quaternion:
    """The rotation by ``yaw_rad`` about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw_rad / 2.0), w=math.cos(yaw_rad / 2.0))


class CycleConverter:
    """Turns cycles, in log-time order, into ROS 2 messages (it remembers the previous cycle's
    time, to tell which sonar readings are new)."""

    def __init__(self) -> None:
        self._previous: tuple[float | None, int] | None = None  # (t_s, log_time_ns)

    def convert(self, fields: Mapping[str, Any], log_time_ns: int) -> list[Ros2Message]:
        """The messages of one cycle (see the module docstring); CycleFieldError on a bad field."""
        header = Header(stamp=stamp(log_time_ns), frame_id=ODOM_FRAME)
        base_header = Header(stamp=stamp(log_time_ns), frame_id=BASE_FRAME)
        out: list[Ros2Message] = []
        x_mm, y_mm = _number(fields, "x_mm"), _number(fields, "y_mm")
        th_deg = _number(fields, "th_deg")
        if x_mm is not None and y_mm is not None and th_deg is not None:
            position = Vector3(x=x_mm / MM_PER_M, y=y_mm / MM_PER_M, z=0.0)
            rotation = yaw_quaternion(math.radians(th_deg))
            out.append(Ros2Message(ODOM_TOPIC, ODOMETRY, self._odometry(
                header, position, rotation, _number(fields, "v_mm_s"),
                _number(fields, "w_deg_s"))))
            transform = TransformStamped(header=header, child_frame_id=BASE_FRAME,
                                         transform=Transform(translation=position,
                                                             rotation=rotation))
            out.append(Ros2Message(TF_TOPIC, TF_MESSAGE, TFMessage(transforms=[transform])))
        vel, rvel = _number(fields, "cmd_vel_mm_s"), _number(fields, "cmd_rvel_deg_s")
        if vel is not None and rvel is not None:
            out.append(Ros2Message(CMD_VEL_TOPIC, TWIST_STAMPED, TwistStamped(
                header=base_header, twist=_twist(vel, rvel))))
        out.extend(self._ranges(fields, log_time_ns))
        battery = _battery(fields, base_header)
        if battery is not None:
            out.append(Ros2Message(BATTERY_TOPIC, BATTERY_STATE, battery))
        return out

    @staticmethod
    def _odometry(header: Header, position: Vector3, rotation: Quaternion,
                  v_mm_s: float | None, w_deg_s: float | None) -> Odometry:
        # Unknown velocities are NaN: the pose is still worth having.
        twist = _twist(math.nan if v_mm_s is None else v_mm_s,
                       math.nan if w_deg_s is None else w_deg_s)
        pose = Pose(position=Point(x=position.x, y=position.y, z=position.z),
                    orientation=rotation)
        return Odometry(
            header=header, child_frame_id=BASE_FRAME,
            pose=PoseWithCovariance(pose=pose, covariance=np.zeros(36, dtype=np.float64)),
            twist=TwistWithCovariance(twist=twist, covariance=np.zeros(36, dtype=np.float64)))

    def _elapsed_ms(self, t_s: float | None, log_time_ns: int) -> float | None:
        """Time since the previous cycle: on the cycle clock (``t_s``, the clock of the sonar
        ages) when both cycles have it, else between their log times; None for the first."""
        previous, self._previous = self._previous, (t_s, log_time_ns)
        if previous is None:
            return None
        if t_s is not None and previous[0] is not None:
            return (t_s - previous[0]) * 1000.0
        return (log_time_ns - previous[1]) / 1e6

    def _ranges(self, fields: Mapping[str, Any], log_time_ns: int) -> list[Ros2Message]:
        readings = _readings(fields, "sonar_mm")
        ages_field = fields.get("sonar_age_ms")
        ages = _readings(fields, "sonar_age_ms") if isinstance(ages_field, list) else None
        dt_ms = self._elapsed_ms(_number(fields, "t_s"), log_time_ns)
        out = []
        for index, range_mm in enumerate(readings):
            if range_mm is None:
                continue
            range_m = _float32(f"sonar_mm[{index}]", range_mm / MM_PER_M)
            age_ms = ages[index] if ages is not None and index < len(ages) else None
            if age_ms is not None and dt_ms is not None and dt_ms > 0 and age_ms >= dt_ms / 2:
                continue  # an old reading, already written in the cycle that brought it
            header = Header(stamp=stamp(log_time_ns), frame_id=sonar_frame(index))
            out.append(Ros2Message(sonar_topic(index), RANGE, Range(
                header=header, radiation_type=Range.ULTRASOUND,
                field_of_view=SONAR_FIELD_OF_VIEW_RAD, min_range=SONAR_MIN_RANGE_M,
                max_range=SONAR_MAX_RANGE_M, range=range_m, variance=0.0)))
        return out


def static_transforms(sonar_poses: Sequence[Any], log_time_ns: int) -> Ros2Message:
    """``/tf_static``: ``base_link`` -> ``sonar_N`` for poses with ``x_mm, y_mm, th_deg``."""
    header = Header(stamp=stamp(log_time_ns), frame_id=BASE_FRAME)
    transforms = [
        TransformStamped(header=header, child_frame_id=sonar_frame(index), transform=Transform(
            translation=Vector3(x=pose.x_mm / MM_PER_M, y=pose.y_mm / MM_PER_M, z=0.0),
            rotation=yaw_quaternion(math.radians(pose.th_deg))))
        for index, pose in enumerate(sonar_poses)
    ]
    return Ros2Message(TF_STATIC_TOPIC, TF_MESSAGE, TFMessage(transforms=transforms))


def _twist(v_mm_s: float, w_deg_s: float) -> Twist:
    return Twist(linear=Vector3(x=v_mm_s / MM_PER_M, y=0.0, z=0.0),
                 angular=Vector3(x=0.0, y=0.0, z=math.radians(w_deg_s)))


def _battery(fields: Mapping[str, Any], header: Header) -> BatteryState | None:
    volts = _number(fields, "battery_v")
    if volts is None:
        return None
    charge_pct = _number(fields, "state_of_charge_pct")
    nan = math.nan
    return BatteryState(
        header=header, voltage=_float32("battery_v", volts), temperature=nan, current=nan,
        charge=nan, capacity=nan, design_capacity=nan,
        percentage=nan if charge_pct is None else _float32("state_of_charge_pct",
                                                           charge_pct / 100.0),
        power_supply_status=BatteryState.POWER_SUPPLY_STATUS_UNKNOWN,
        power_supply_health=BatteryState.POWER_SUPPLY_HEALTH_UNKNOWN,
        # The log does not say which battery is fitted (Pioneers ship with sealed lead-acid).
        power_supply_technology=BatteryState.POWER_SUPPLY_TECHNOLOGY_UNKNOWN,
        present=True, cell_voltage=np.zeros(0, dtype=np.float32),
        cell_temperature=np.zeros(0, dtype=np.float32), location="", serial_number="")


def _number(fields: Mapping[str, Any], name: str) -> float | None:
    """A numeric field as a finite float, None when absent, null or not finite."""
    value = fields.get(name)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CycleFieldError(f"field {name}: expected a number or null, got {value!r}")
    number = float(value)
    return number if math.isfinite(number) else None


def _float32(name: str, value: float) -> float:
    """``value`` for a float32 field (CycleFieldError when it is beyond float32's range)."""
    if abs(value) > FLOAT32_MAX:
        raise CycleFieldError(f"field {name}: {value!r} is out of range for a float32 field")
    return value


def _readings(fields: Mapping[str, Any], name: str) -> list[float | None]:
    """A list of per-sonar numbers (null entries stay None); [] when absent or null."""
    value = fields.get(name)
    if value is None:
        return []
    if not isinstance(value, list):
        raise CycleFieldError(f"field {name}: expected a list of numbers, got {value!r}")
    out: list[float | None] = []
    for i, item in enumerate(value):
        if item is None:
            out.append(None)
        elif isinstance(item, bool) or not isinstance(item, int | float):
            raise CycleFieldError(f"field {name}[{i}]: expected a number or null, got {item!r}")
        else:
            out.append(float(item) if math.isfinite(item) else None)
    return out
