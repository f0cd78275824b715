"""The README's "Subscribing from another stack" example works as shown (issue 4)."""
import re
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[1]


def _example() -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split("### Subscribing from another stack", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_subscriber_example_receives_depth_and_pressure(start_process, tmp_path):
    code = _example()
    assert len(code.strip().splitlines()) <= 14, "a short example"
    graph = start_process([sys.executable, "-m", "vbs_bringup.launcher", "--real-time",
                           "--nodes", "plant,driver", "--runs-dir", str(tmp_path),
                           "--run-name", "readme", "--no-summary"], name="graph")
    example = tmp_path / "example.py"
    example.write_text(code)
    listener = start_process([sys.executable, str(example)], name="example")
    deadline = time.monotonic() + 40
    while time.monotonic() < deadline:
        out = listener.output()
        if "depth " in out and "pressure " in out:
            break
        time.sleep(0.2)
    out = listener.output()
    assert re.search(r"depth -?\d+\.\d\d m", out), out[-2000:] + graph.output()[-2000:]
    # at the surface: about one atmosphere (101325 Pa) plus < 1 m of water
    pressures = [float(p) for p in re.findall(r"pressure (\d+) Pa", out)]
    assert pressures and all(95_000 < p < 112_000 for p in pressures)
