"""Printable markers, boards and cube nets at exact physical scale (SVG, PDF and PNG), under the names
they have always had here: ``from robosight.markers.generate import ...`` keeps working.

The code, and the description of sheets, units and print scale, live in the package
:mod:`robosight.markers.printing`; this module re-exports its public names.
"""

# One list of names, the package's: a star import takes exactly its ``__all__``.
from robosight.markers.printing import *  # noqa: F403
from robosight.markers.printing import __all__ as __all__
