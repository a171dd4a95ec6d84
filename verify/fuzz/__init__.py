"""Testing by many traces: hypothesis strategies of the spec's inputs, seeded trace
generation, the batched product of supervisor and monitors, fuzz campaigns with shrinking,
robustness-guided falsification, and runtime monitors.

It imports ``automaton``, ``verify.logic`` and ``verify.check``.
"""

from verify.fuzz.campaign import Campaign, FoundViolation, fuzz
from verify.fuzz.falsify import Falsification, falsify, random_search
from verify.fuzz.monitor import (
    Monitor,
    MonitorRun,
    Violation,
    first_violation,
    monitor_trace,
    monitorable,
    monitors,
)
from verify.fuzz.shape import TaskShape, task_shape
from verify.fuzz.strategies import (
    CONFIDENCE_MODELS,
    INVALID_KINDS,
    Sample,
    confidence,
    invalid_sample,
    task_traces,
    traces,
)

__all__ = [
    "CONFIDENCE_MODELS",
    "INVALID_KINDS",
    "Campaign",
    "Falsification",
    "FoundViolation",
    "Monitor",
    "MonitorRun",
    "Sample",
    "TaskShape",
    "Violation",
    "confidence",
    "falsify",
    "first_violation",
    "fuzz",
    "invalid_sample",
    "monitor_trace",
    "monitorable",
    "monitors",
    "random_search",
    "task_shape",
    "task_traces",
    "traces",
]
