"""Motion control: controllers that turn a pose and a goal into a body velocity command."""

from .waypoint import WaypointController, WaypointParams

__all__ = ["WaypointController", "WaypointParams"]
