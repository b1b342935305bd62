"""Task functions of tests/test_distributed.py: module-level, so that the
worker processes import them by name."""

import os


def square(task):
    """``{"y": x**2, "pid": ...}``; raises ValueError for a task with ``fail``."""
    if task.get("fail"):
        raise ValueError(f"task {task['x']} fails on purpose")
    return {"y": task["x"] ** 2, "pid": os.getpid()}


def no_dict(task):
    return [task]
