"""Deployment on a real drone (paper §V-B2, §VI): safety envelope, policy runner, depth estimation, recordings.

Nothing here imports ROS; the ROS 1 node (``ros/vertinav_bebop_node.py``) imports
``rospy`` itself. See docs/deploy.md for the flight run-book.
"""

from vertinav.deploy.envelope import (
    HOVER,
    PAPER_ENVELOPE,
    PAPER_LEVELS,
    EnvelopeAction,
    SafetyEnvelope,
    Twist,
    Velocity,
    from_twist,
    to_twist,
)
from vertinav.deploy.runner import Command, PolicyRunner

__all__ = ["HOVER", "PAPER_ENVELOPE", "PAPER_LEVELS", "Command", "EnvelopeAction", "PolicyRunner", "SafetyEnvelope",
           "Twist", "Velocity", "from_twist", "to_twist"]
