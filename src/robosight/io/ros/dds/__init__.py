"""Live ROS 2 topics without rclpy: Cyclone DDS (the ``cyclonedds`` package) speaking ROS 2's topic
names, type names, CDR layout and default QoS.

- :mod:`~robosight.io.ros.dds.idl`: the messages (std_msgs/Header, builtin_interfaces/Time,
  sensor_msgs Image, CompressedImage, CameraInfo, RegionOfInterest, geometry_msgs Point, Quaternion,
  Pose, PoseStamped, Pose2D, PoseWithCovariance, vision_msgs (Humble) Detection2DArray, Detection2D,
  ObjectHypothesisWithPose, ObjectHypothesis, BoundingBox2D, Pose2D, Point2D) with a fast path for
  image bytes.
- :mod:`~robosight.io.ros.dds.participant`: ``rt/<topic>`` names, ROS 2 default QoS (reliable, keep
  last 10, volatile), loopback-only discovery by default.
- :class:`Ros2Publisher`, :class:`DdsSink` (a pipeline's images and detections out),
  :class:`DdsImageSource` (images in); :mod:`~robosight.io.ros.dds.convert` between robosight's arrays
  and the messages; :mod:`~robosight.io.ros.dds.measure` for latency and throughput.

What was exercised (tests/io/ros/test_dds_*.py, cyclonedds 11.0.1 on Linux):

- CDR layout: for every message type, the bytes our classes serialize equal rosbags'
  ``serialize_cdr`` of the same message in its ROS2_HUMBLE typestore (vision_msgs registered from
  faithful Humble ``.msg`` text), with odd image steps, empty arrays, unicode frame ids and
  detections with several hypotheses, and they decode back; the DDS type names are
  ``pkg::msg::dds_::Name_``, as rmw_cyclonedds names them.
- Transport: two Python processes, each with Cyclone on the loopback interface, exchanging
  sensor_msgs/Image (pixels exact) and vision_msgs/Detection2DArray; :class:`DdsImageSource` turning
  a publisher's messages into frames, bad ones counted.

What was not: no real ROS 2 node (rclcpp/rclpy with rmw_cyclonedds) took part, so discovery with one,
its XTypes type-information matching and ROS 2's ``ros_discovery_info`` graph topic (not published
here: ``ros2 topic list`` may not show these topics, while ``ros2 topic echo`` of a named topic
should) are untested; no other DDS vendor (Fast DDS, Connext) was tried; nothing beyond 127.0.0.1.

Everything here needs the ``dds`` extra; importing this package does not (its names load lazily).
"""

from __future__ import annotations

from typing import Any

from robosight.lazy import lazy_attribute

__all__ = ["DdsImageSource", "DdsSink", "Ros2Publisher", "open_participant"]

_LAZY = {
    "DdsImageSource": "robosight.io.ros.dds.subscriber",
    "DdsSink": "robosight.io.ros.dds.publisher",
    "Ros2Publisher": "robosight.io.ros.dds.publisher",
    "open_participant": "robosight.io.ros.dds.participant",
}


def __getattr__(name: str) -> Any:
    return lazy_attribute(__name__, _LAZY, name)
