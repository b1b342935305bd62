"""``python -m benchmarks [NAME ...] [--quick] [--list] [--tables] [--out DIR]``.

Runs the named benchmarks and studies (all of them without names), each
writing ``<out>/<name>.json`` with a ``metadata`` block, then regenerates
docs/results.md and the table part of benchmarks/README.md from
``benchmarks/results``. ``--quick`` runs a small version of each into
``benchmarks/results/quick`` (git-ignored), to check that everything runs,
with jaxbiped's persistent compilation cache on; its numbers are not results. ``--tables`` only regenerates the tables.
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path

from . import metadata, registry, tables

RESULTS = Path(__file__).resolve().parent / "results"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description=__doc__.split("\n\n")[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "names", nargs="*", metavar="NAME", help="benchmarks or studies to run (default: all)"
    )
    ap.add_argument("--quick", action="store_true", help="small sizes, into results/quick")
    ap.add_argument(
        "--list", action="store_true", help="list the benchmarks and studies, then exit"
    )
    ap.add_argument("--tables", action="store_true", help="only regenerate the tables")
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="results directory (default: results/, or results/quick with --quick)",
    )
    a = ap.parse_args(argv)
    try:
        mods = [registry.load(n) for n in (a.names or registry.ALL)]
    except ValueError as e:
        ap.error(str(e))
    if a.list:
        for group, names in (("benchmarks", registry.BENCHMARKS), ("studies", registry.STUDIES)):
            print(f"{group}:")
            for n in names:
                m = registry.load(n)
                print(f"  {n:<18} {m.COMPARES}\n  {'':<18} quick: {m.QUICK}")
        return 0
    if a.tables:
        for path in tables.write_all(RESULTS):
            print(f"wrote {path}")
        return 0
    out = a.out if a.out is not None else (RESULTS / "quick" if a.quick else RESULTS)
    if a.quick:
        # a second quick run loads most programs instead of compiling them; the full
        # run does not, since it reports compile times
        import jaxbiped

        print(f"quick: persistent compilation cache in {jaxbiped.enable_compilation_cache()}")
    failed = []
    for m in mods:
        settings = dict(m.QUICK if a.quick else m.FULL)
        print(f"== {m.NAME} ({'quick' if a.quick else 'full'}: {settings})", flush=True)
        t0 = time.perf_counter()
        try:
            results = m.run(**settings)
        except Exception:  # one failing benchmark must not lose the others' results
            traceback.print_exc()
            failed.append(m.NAME)
            continue
        meta = metadata.collect(a.quick, settings)
        meta["wall_seconds"] = time.perf_counter() - t0
        path = metadata.write_results(out / f"{m.NAME}.json", meta, results)
        print(f"== {m.NAME}: {meta['wall_seconds']:.0f} s, wrote {path}", flush=True)
    for path in tables.write_all(RESULTS):
        print(f"wrote {path}")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
