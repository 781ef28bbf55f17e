"""`make bench` / `make bench-quick`: run every figure, print a table, write results.json.

Each module in FIGURES has ``run(quick: bool) -> dict`` returning its keys. Absolute times on a
shared machine are noisy, so every timing comes with a ratio against a baseline measured in the
same run (dense sampling, IK from scratch, a plain search...).
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
import time
from pathlib import Path

FIGURES = ("legality", "routes", "crossing", "verify", "checker", "scaling", "batch")
HERE = Path(__file__).resolve().parent


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="smaller sizes, under 45 s")
    ap.add_argument("--only", nargs="*", default=None, help="run only these figure modules")
    ap.add_argument("--out", default=str(HERE / "out" / "results.json"),
                    help="results file (default: the untracked benchmarks/out/)")
    args = ap.parse_args(argv)
    results: dict = {"machine": machine(), "quick": args.quick}
    t0 = time.perf_counter()
    for name in args.only or FIGURES:
        mod = importlib.import_module(f"benchmarks.{name}")
        t1 = time.perf_counter()
        figures = mod.run(args.quick)
        results.update(figures)
        print(f"[{name}: {time.perf_counter() - t1:.1f} s]", file=sys.stderr)
    results["total_s"] = round(time.perf_counter() - t0, 1)
    width = max(len(k) for k in results)
    for k, v in results.items():
        if k != "machine":
            print(f"{k:<{width}}  {v}")
    from planner.io.atomic import atomic_write_text

    Path(args.out).parent.mkdir(parents=True, exist_ok=True)

    # Keep the figures other runs wrote (make bench-peers adds its peer_* keys to this file).
    try:
        previous = json.loads(Path(args.out).read_text())
    except (OSError, ValueError):
        previous = {}
    merged = {**{k: v for k, v in previous.items() if k not in results}, **results}
    atomic_write_text(args.out, json.dumps(merged, indent=2) + "\n")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
