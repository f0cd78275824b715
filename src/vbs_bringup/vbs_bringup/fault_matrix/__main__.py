"""``python -m vbs_bringup.fault_matrix [--groups kill,fault,split,hil] [--only driver]``:
run the fault matrix (vbs_bringup.fault_matrix.cases) and write ``<out>/fault_matrix.md``
and ``<out>/results.yaml``. Exit status 0 when every case passed, 1 otherwise."""
from __future__ import annotations

import argparse
import shlex
import signal
import sys
from pathlib import Path

import yaml

from vbs_bringup.fault_matrix.cases import select
from vbs_bringup.fault_matrix.report import write_table
from vbs_bringup.fault_matrix.runner import result_dict, run_case


def _domains(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vbs_bringup.fault_matrix", description=__doc__)
    ap.add_argument("--groups", default="kill,fault,split,hil",
                    help="comma-separated: kill, fault, split, hil, quick")
    ap.add_argument("--only", action="append", help="run only cases whose name contains this")
    ap.add_argument("--out", default="runs/faults", help="where the cases and the table go")
    ap.add_argument("--rtf", type=float, default=5.0, help="the plant's real-time factor")
    ap.add_argument("--domains", default="203-232",
                    help="ROS domain ids to cycle through, one per case (default 203-232: "
                         "clear of the test suite's 100-202)")
    args = ap.parse_args(argv)
    try:
        cases = select(args.groups.split(","), args.only)
    except ValueError as exc:
        print(f"fault_matrix: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    domains = _domains(args.domains)
    command = "python -m vbs_bringup.fault_matrix " + " ".join(
        shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    results = []
    # Ctrl-C / SIGTERM end the run after the running case's clean-up (its launchers stopped),
    # also when started in the background, where a shell leaves SIGINT ignored
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        _run(cases, out, domains, args, command, results)
    except KeyboardInterrupt:
        print(f"[faults] interrupted after {len(results)} case(s)", flush=True)
        return 130
    print(f"[faults] {sum(r['passed'] for r in results)}/{len(results)} passed; table: "
          f"{out / 'fault_matrix.md'}", flush=True)
    return 0 if all(r["passed"] for r in results) else 1


def _run(cases, out: Path, domains: list[int], args, command: str, results: list) -> None:
    for i, case in enumerate(cases):
        print(f"[faults] {i + 1}/{len(cases)} {case.name} (domain {domains[i % len(domains)]})",
              flush=True)
        r = result_dict(run_case(case, out, domains[i % len(domains)], rtf=args.rtf,
                                 say=lambda text: print(text, flush=True)))
        results.append(r)
        print(f"[faults]   max true depth {r['max_depth_m']} m, {r['outcome']} "
              f"{r['outcome_after_s']} s, bag: {r['bag']}, "
              f"{'PASS' if r['passed'] else 'FAIL: ' + r['why']}", flush=True)
        (out / "results.yaml").write_text(yaml.safe_dump(results, sort_keys=False))
        write_table(results, out / "fault_matrix.md", command, args.rtf)


if __name__ == "__main__":
    sys.exit(main())
