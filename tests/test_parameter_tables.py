"""The parameter tables of the package READMEs are generated from the nodes' spec tables,
so the docs cannot drift: each block between ``<!-- parameters: module.ATTRIBUTE -->`` and
``<!-- end parameters -->`` equals ``vbs_sim.parameters.markdown_table`` of that table, and
every node's table is in a README.

Regenerate after changing a table:  .venv/bin/python tests/test_parameter_tables.py
"""
from __future__ import annotations

import importlib
import re
import sys
from pathlib import Path

import pytest
from vbs_sim.parameters import markdown_table

ROOT = Path(__file__).resolve().parents[1]
READMES = sorted((ROOT / "src").glob("*/README.md"))
BLOCK = re.compile(r"(<!-- parameters: (?P<ref>[\w.]+) -->\n)(?P<body>.*?)(<!-- end parameters -->)",
                   re.S)
NODE_TABLES = ["vbs_sim.nodes.plant_params", "vbs_drivers.nodes.driver_params",
               "vbs_drivers.nodes.hil_plant_params", "vbs_control.nodes.depth_controller_params",
               "vbs_bringup.nodes.recorder_params", "vbs_bringup.nodes.mission_params",
               "vbs_bringup.nodes.replay_params", "vbs_bringup.nodes.foxglove_params"]


def table_of(ref: str) -> str:
    """``module.ATTRIBUTE`` (a tuple of ParamSpecs; ATTRIBUTE defaults to PARAMETERS)."""
    module, _, attr = ref.rpartition(".")
    if not attr.isupper():
        module, attr = ref, "PARAMETERS"
    return markdown_table(getattr(importlib.import_module(module), attr))


def rendered(text: str) -> str:
    return BLOCK.sub(lambda m: m.group(1) + table_of(m.group("ref")) + m.group(4), text)


@pytest.mark.parametrize("readme", READMES, ids=lambda p: p.parent.name)
def test_readme_parameter_tables_are_the_generated_ones(readme):
    text = readme.read_text()
    assert rendered(text) == text, (f"{readme.relative_to(ROOT)}: a parameter table is out of "
                                    "date; run .venv/bin/python tests/test_parameter_tables.py")


def test_every_node_table_is_in_a_readme():
    refs = {m.group("ref") for readme in READMES for m in BLOCK.finditer(readme.read_text())}
    modules = {ref if ref.split(".")[-1].islower() else ref.rpartition(".")[0] for ref in refs}
    assert set(NODE_TABLES) <= modules, f"no README table for {set(NODE_TABLES) - modules}"


if __name__ == "__main__":
    for path in READMES:
        text = path.read_text()
        if rendered(text) != text:
            path.write_text(rendered(text))
            print(f"updated {path.relative_to(ROOT)}")
    sys.exit(0)
