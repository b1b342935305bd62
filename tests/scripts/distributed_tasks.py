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


def power(x, p=2, fail=None):
    """``(x**p, pid)``: a plain function of positional and keyword arguments,
    for `distributed.map_calls`; raises ValueError where ``x == fail``."""
    if x == fail:
        raise ValueError(f"call with x = {x} fails on purpose")
    return x**p, os.getpid()
