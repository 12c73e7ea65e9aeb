"""Orchestration across processes and machines: the Ray / subprocess sweep (``sweep.py``)."""
