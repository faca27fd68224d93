import sys
from pathlib import Path

# The experiments in research/ and the benchmark modules they build on (baselines,
# bench_throughput, prototype in benchmarks/) are scripts, not an installed package.
ROOT = Path(__file__).resolve().parents[2]
for folder in ("benchmarks", "research"):
    sys.path.insert(0, str(ROOT / folder))
