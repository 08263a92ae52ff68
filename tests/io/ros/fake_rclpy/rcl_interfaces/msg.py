"""Stand-in for ROS 2's generated rcl_interfaces message classes (see ../fake_rosidl.py)."""

from fake_rosidl import module_getattr

__getattr__ = module_getattr("rcl_interfaces")
