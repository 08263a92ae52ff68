"""rclpy.qos stand-in: the one profile the node names (QoS itself is not modelled)."""

qos_profile_sensor_data = "qos_profile_sensor_data"
