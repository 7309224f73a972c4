"""``bbme ros2``: the detector as a ROS 2 node (``pip install 'bbme[ros2]'``, or a sourced ROS 2).

Importing this package imports no ROS module; :func:`missing` says whether
the ROS 2 Python packages can be imported, and :mod:`bbme.ros2.node` (which
imports them) holds the node. Topics, parameters and messages are described
in :mod:`bbme.ros2.node`.
"""

from __future__ import annotations

import importlib

__all__ = ["missing", "INSTALL_HINT"]

INSTALL_HINT = ("pip install 'bbme[ros2]' (ROS 2's Python wheels), or source a ROS 2 installation "
                "(source /opt/ros/<distro>/setup.bash)")

#: Modules the node cannot run without.
REQUIRED = ("rclpy", "sensor_msgs.msg", "std_msgs.msg", "geometry_msgs.msg")


def missing() -> str | None:
    """Why the node cannot run here (one line naming what to install), or ``None`` when it can."""
    for name in REQUIRED:
        try:
            importlib.import_module(name)
        except ImportError as exc:  # also a wheel whose shared libraries cannot be loaded
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            return f"bbme ros2 needs ROS 2's Python packages ({name}: {reason}); {INSTALL_HINT}"
    return None
