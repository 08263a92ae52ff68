"""YAML reading shared by the file formats (camera files, marker bodies)."""

from __future__ import annotations

import re

import yaml


class Yaml12SafeLoader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e-05`` as a float.

    PyYAML implements YAML 1.1, where a float needs a dot; C++ writers (yaml-cpp in ROS, OpenCV) emit
    ``1e-05``, which plain ``safe_load`` would return as a string.
    """


Yaml12SafeLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9]+(?:\.[0-9]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)
