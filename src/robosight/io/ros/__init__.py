"""ROS without installing ROS: bags (ROS 1, ROS 2 sqlite3/mcap) in and out, MCAP with Foxglove's schemas,
Foxglove's live server, and ROS 2 topics over DDS (Cyclone) that follow ROS 2's naming and CDR layout.

Everything here needs the ``ros`` extra (``dds`` for live topics); the packages are imported lazily, so
importing :mod:`robosight.io` never needs them.
"""
