"""Evaluation tools: the Table I protocol's flying part (``protocol``), the seed-level Table I
(``seed_table``), the validation table that chooses a reading or a recipe (``validation_table``), the
tuning protocol's grid and winners (``tuning``), learning curves over seeds (``curves``), flying kept
trials again (``reflight``), map roles (``splits``), trial recordings and trial videos.

Trials are recorded in vertinav's one flight format (``vertinav.deploy.recording``:
MCAP of ROS 1 messages, read back with ``read_flight``).
"""
