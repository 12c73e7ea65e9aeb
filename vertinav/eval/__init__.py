"""Evaluation tools: the Table I protocol's flying part, trial recordings and trial videos.

Trials are recorded in vertinav's one flight format (``vertinav.deploy.recording``:
MCAP of ROS 1 messages, read back with ``read_flight``).
"""
