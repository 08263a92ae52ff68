"""ROS 2 naming, ROS 2's default QoS and the loopback-only Cyclone configuration."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

pytest.importorskip("cyclonedds")
from cyclonedds.qos import Policy  # noqa: E402

from robosight.errors import InputError  # noqa: E402
from robosight.io.ros.dds.participant import dds_topic_name, loopback_config, ros2_default_qos  # noqa: E402


@pytest.mark.parametrize(("ros", "dds"), [("/camera/image_raw", "rt/camera/image_raw"),
                                          ("camera/image_raw", "rt/camera/image_raw"), ("/a", "rt/a")])
def test_ros_topic_maps_to_rt_prefixed_dds_topic(ros, dds):
    assert dds_topic_name(ros) == dds


@pytest.mark.parametrize("bad", ["", "/", "/a b", "/a//b", "~/x"])
def test_bad_topic_names_are_refused(bad):
    with pytest.raises(InputError):
        dds_topic_name(bad)


def test_default_qos_is_ros2_default_profile():
    qos = ros2_default_qos()
    assert qos[Policy.History] == Policy.History.KeepLast(10)
    assert qos[Policy.Durability] == Policy.Durability.Volatile
    assert isinstance(qos[Policy.Reliability], Policy.Reliability.Reliable)


def test_loopback_config_selects_127_0_0_1_without_multicast():
    root = ET.fromstring(loopback_config(max_participants=8))
    assert [e.get("address") for e in root.iter("NetworkInterface")] == ["127.0.0.1"]
    assert root.find("Domain/General/AllowMulticast").text == "false"
    assert [e.get("address") for e in root.iter("Peer")] == ["127.0.0.1"]
    assert root.find("Domain/Discovery/MaxAutoParticipantIndex").text == "7"
