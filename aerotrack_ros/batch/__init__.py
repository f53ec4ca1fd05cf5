"""Batch replay: many bags (or benchmark runs) through ``aerotrack-replay``, one Ray task each.

Ray is optional (``pip install .[batch]``); nothing here imports it until a batch actually runs on it,
so the node and replay never need it.
"""

from aerotrack_ros.batch.dispatch import BatchOptions, run_jobs
from aerotrack_ros.batch.jobs import JobResult, ReplayJob, input_key

__all__ = ["BatchOptions", "JobResult", "ReplayJob", "input_key", "run_jobs"]
