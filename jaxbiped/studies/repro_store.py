"""Resumable stages: each finished stage's result is a JSON file, written atomically.

`StageStore.run(name, key, fn)` returns the saved result of stage `name` if
its file exists with the same `key` (a hash of the inputs that determine
it); otherwise it runs `fn()`, saves its plain-data result with
`jaxbiped.io.atomic_write_json` and returns it. A run killed mid-stage
leaves no partial file, so the rerun repeats only the unfinished stage.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from .. import io


class StageStore:
    """Stage results under `out_dir/stages/NAME.json`; `log` prints progress lines when enabled."""

    def __init__(self, out_dir, progress: bool = True):
        self.dir = Path(out_dir) / "stages"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.progress = progress
        self.seconds: dict = {}  # name -> seconds the stage took (when it was computed)
        self.loaded: list = []  # names loaded from disk in this run
        self.t0 = time.perf_counter()

    def path(self, name: str) -> Path:
        return self.dir / f"{name}.json"

    def load(self, name: str, key: str):
        """The saved result of `name` if present with this `key`, else None."""
        p = self.path(name)
        if not p.exists():
            return None
        try:
            d = json.loads(p.read_text())
        except (OSError, ValueError):
            return None
        if d.get("key") != key:
            return None
        self.seconds[name] = d.get("seconds", float("nan"))
        return d

    def run(self, name: str, key: str, fn):
        saved = self.saved(name, key)
        if saved is not None:
            return saved
        self.log(f"{name}: running ...")
        t0 = time.perf_counter()
        result = fn()
        return self.put(name, key, result, time.perf_counter() - t0)

    def saved(self, name: str, key: str):
        """The saved result of `name` under `key` (noted as loaded), or None."""
        saved = self.load(name, key)
        if saved is None:
            return None
        self.loaded.append(name)
        self.log(f"{name}: loaded from {self.path(name)}")
        return saved["result"]

    def put(self, name: str, key: str, result, seconds: float):
        """Save `result` of `name` under `key` (atomically); returns `result`."""
        io.atomic_write_json(self.path(name), {"key": key, "seconds": seconds, "result": result})
        self.seconds[name] = seconds
        self.log(f"{name}: done in {seconds:.0f} s")
        return result

    def log(self, msg: str):
        if self.progress:
            el = time.perf_counter() - self.t0
            print(f"[reproduce {el:6.0f} s] {msg}", file=sys.stderr, flush=True)
