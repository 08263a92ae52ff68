"""Stand-in for ROS 2's generated tf2_msgs message classes (see ../fake_rosidl.py)."""

from fake_rosidl import module_getattr

__getattr__ = module_getattr("tf2_msgs")
