"""The importer fuzz at full count: ``python benchmarks/fuzz_import.py [N]`` (default 10,000).

Runs ``tests/test_import_fuzz.py`` with ``DRIFTGUARD_FUZZ_EXAMPLES=N`` and writes
``benchmarks/results/fuzz_import.json``: examples, seconds, and per mutation kind how many
imports were refused with a clean error and how many were harmless (stored). Any other
outcome — another exception, a half-written store — fails the run.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10_000
    os.environ["DRIFTGUARD_FUZZ_EXAMPLES"] = str(n)
    sys.path.insert(0, str(ROOT))
    import pytest

    from tests import test_import_fuzz as fuzz

    t0 = time.perf_counter()
    code = pytest.main(["-q", "-p", "no:cacheprovider", str(ROOT / "tests/test_import_fuzz.py")])
    seconds = time.perf_counter() - t0
    outcomes: dict[str, dict[str, int]] = {}
    for (kind, outcome), count in sorted(fuzz.OUTCOMES.items()):
        outcomes.setdefault(kind, {})[outcome] = count
    result = {
        "command": f"python benchmarks/fuzz_import.py {n}",
        "examples_requested": n,
        "examples_run": sum(fuzz.OUTCOMES.values()),
        "passed": code == 0,
        "seconds": seconds,
        "outcomes_by_mutation": outcomes,
    }
    out = ROOT / "benchmarks" / "results" / "fuzz_import.json"
    out.write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))
    sys.exit(int(code))


if __name__ == "__main__":
    main()
