"""The fault matrix as a Markdown table (written after every case, so a long run shows its
progress), with the command that reran it."""
from __future__ import annotations

from pathlib import Path

HEADER = ("| case | fault | at | true depth at fault [m] | max true depth after [m] | outcome |"
          " bag (vehicle computer) | what the software did | SHM errors | pass |\n"
          "|---|---|---|---|---|---|---|---|---|---|\n")


def _num(x, fmt="{:.1f}"):
    return "-" if x is None else fmt.format(x)


def row(r: dict) -> str:
    outcome = r["outcome"]
    if r.get("outcome_after_s") is not None:
        outcome += f" +{r['outcome_after_s']:.0f} s"
    verdict = "yes" if r["passed"] else f"**no**: {r['why']}"
    fault = {"kill": f"SIGKILL {r['target']}", "split": f"SIGKILL {r['target']}",
             "hil": f"SIGKILL {r['target']} (HIL)"}.get(r["group"], r["target"])
    return (f"| {r['case']} | {fault} | {r['phase']} ({r['trigger']}) | "
            f"{_num(r['depth_at_fault_m'])} | {_num(r['max_depth_m'], '{:.2f}')} | {outcome} |"
            f" {r['bag']} | {r['notes'] or '-'} | {r['shm_errors']} | {verdict} |\n")


def write_table(results: list[dict], path: Path, command: str, rtf: float) -> None:
    passed = sum(r["passed"] for r in results)
    text = (f"# Fault matrix\n\nMeasured with `{command}` (plant free-running at a real-time "
            f"factor of {rtf:g}; the true depth from `plant/state`; rated depth 60 m). "
            f"{passed} of {len(results)} cases pass.\n\n" + HEADER
            + "".join(row(r) for r in results))
    path.write_text(text)
