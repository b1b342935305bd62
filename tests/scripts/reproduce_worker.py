"""Subprocess side of the kill-and-resume test in tests/test_reproduce.py.

usage: reproduce_worker.py OUT_DIR

`jaxbiped.reproduce` on that file's TINY grid, its stage computations
replaced by the synthetic ones there (each made to take DELAY seconds, so
that a kill can land inside a stage as well as between stages and in the
report and figures).
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parents[1]))
from test_reproduce import STAGE_FUNCTIONS, TINY, FakeStages  # noqa: E402

from jaxbiped.studies import repro_stages, reproduce  # noqa: E402

DELAY = 0.1  # s


def _slow(f):
    def g(*args, **kwargs):
        time.sleep(DELAY)
        return f(*args, **kwargs)

    return g


if __name__ == "__main__":
    fake = FakeStages(failed_set=4)
    for name in STAGE_FUNCTIONS:
        setattr(repro_stages, name, _slow(getattr(fake, name)))
    reproduce(sys.argv[1], config=TINY, progress=False)
