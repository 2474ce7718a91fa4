"""``python -m bench.kernels``: the compiled kernels' one-time costs, each in a fresh process:
importing numba, compiling every kernel the first time (an empty cache), and loading them from
numba's cache (every later process: each of ``--processes``, a farm's task, a new session)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

PROBE = """
import json, time
started = time.perf_counter()
from cloth_retarget.core import compiled
kernels = compiled.load()
loaded = time.perf_counter()
steps = list(compiled.compile_all())
print(json.dumps({"status": compiled.status(), "import_s": loaded - started,
                  "kernels": len(steps), "compile_s": time.perf_counter() - loaded}))
"""


def probe(cache: str) -> dict:
    done = subprocess.run([sys.executable, "-c", PROBE], cwd=REPO, capture_output=True, text=True, check=True,
                          env={**os.environ, "NUMBA_CACHE_DIR": cache})
    return json.loads(done.stdout.splitlines()[-1])


def measure() -> dict:
    """Which path runs here, numba's import, the first compile, and the load from the cache (s)."""
    with tempfile.TemporaryDirectory() as cache:
        first, cached = probe(cache), probe(cache)
    return {"status": first["status"], "kernels": first["kernels"], "import_s": cached["import_s"],
            "first_compile_s": first["compile_s"], "cached_s": cached["compile_s"]}


def print_figures(figures: dict) -> None:
    print(f"Kernels: {figures['status']}; importing numba {figures['import_s']:.2f} s, compiling the "
          f"{figures['kernels']} kernels {figures['first_compile_s']:.1f} s the first time (shown as "
          f"progress), {figures['cached_s']:.2f} s from numba's cache")


if __name__ == "__main__":
    print_figures(measure())
