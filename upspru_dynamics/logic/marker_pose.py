"""
Which pose dynamics_node's ``robot_markers`` draws, without ROS.

The markers show the robot at the last setpoint judged, served or not. A
setpoint that cannot be drawn (a non-finite value, a quaternion far from
unit length, a position beyond ``MARKER_REACH``: hostile input) leaves the
last drawable one in place.
"""

import math

#: [m] a setpoint farther than this from the base origin is not drawn: the last one is.
MARKER_REACH = 10.0


class MarkerPose:
    """The pose to draw: the last drawable pose taken (None before the first)."""

    __slots__ = ('pose',)

    def __init__(self):
        self.pose = None            # (position [m] (3,), orientation (x, y, z, w)) as lists

    def take(self, position, orientation):
        """Take the last judged setpoint's pose (lists); return the pose to draw, or None."""
        norm = math.sqrt(sum(v * v for v in orientation))
        if (all(map(math.isfinite, position + orientation)) and 0.5 <= norm <= 2.0
                and max(map(abs, position)) <= MARKER_REACH):
            self.pose = (position, orientation)
        return self.pose


__all__ = ['MARKER_REACH', 'MarkerPose']
