"""The base of :mod:`topo_spn.ros`' errors (no rclpy import: commands import it cheaply)."""

from topo_spn.errors import TopoSpnError


class RosError(TopoSpnError):
    """A topic, message type, received message or node parameter that cannot be used; lets a
    caller catch one type for the ROS side."""
