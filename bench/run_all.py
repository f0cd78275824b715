"""`make bench`: every benchmark in turn (each prints ratios to its own in-process baseline)."""
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHES = ["bench_physics.py", "bench_recorder.py", "bench_graph.py"]

if __name__ == "__main__":
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", "77")
    failed = []
    for bench in BENCHES:
        print(f"\n=== {bench} ===", flush=True)
        if subprocess.run([sys.executable, str(HERE / bench)]).returncode != 0:
            failed.append(bench)
    print("\n(control scenarios: make bench-control)")
    sys.exit(1 if failed else 0)
