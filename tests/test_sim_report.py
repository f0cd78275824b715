"""The design report command writes every table (paper next to computed) and figure."""
import csv
import json

import pytest
from vbs_sim.report import build_report

FIGURES = ["fig2_range.png", "fig3_range_hotel.png", "fig5b_tank_pressure.png",
           "fig8_heave.png", "fig9_energy.png"]
TABLES = ["table1_buckling", "table2_heave", "tank_pressure", "energy_60m", "range_fig2"]


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    build_report(out)
    return out


def test_report_writes_markdown_figures_and_tables(report_dir):
    md = (report_dir / "report.md").read_text()
    for f in FIGURES:
        assert (report_dir / f).stat().st_size > 10_000, f     # a real plot, not empty
        assert f in md
    data = json.loads((report_dir / "tables.json").read_text())
    for name in TABLES:
        assert name in data
        with open(report_dir / f"{name}.csv") as fh:
            header = next(csv.reader(fh))
        assert any("paper" in c for c in header) and any("computed" in c for c in header), name


def test_report_states_the_discrepancies_with_both_numbers(report_dir):
    md = (report_dir / "report.md").read_text()
    assert "0.699 m/s" in md and "0.71 m/s" in md
    assert "86.8 s" in md and "85 s" in md
    assert "457/610/762 m" in md and "560/740/930 m" in md


def test_report_table1_rows_match_the_paper_to_0p1_mpa(report_dir):
    rows = json.loads((report_dir / "tables.json").read_text())["table1_buckling"]["rows"]
    assert len(rows) == 4
    for r in rows:
        assert abs(r["computed P_cr [MPa]"] - r["paper P_cr [MPa]"]) < 0.05
