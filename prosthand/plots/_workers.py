"""Rendering several figures at once in forked processes: :mod:`prosthand._workers` (outside this package, so
that forking helpers does not import matplotlib), under its former name."""

from .._workers import (Batch, Standby, StandbyBatch, can_fork, run_jobs, start_jobs)  # noqa: F401

__all__ = ["Batch", "Standby", "StandbyBatch", "can_fork", "run_jobs", "start_jobs"]
