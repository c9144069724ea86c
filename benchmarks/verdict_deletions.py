"""Delete one check of the verdict at a time and see which test catches it.

`python -m benchmarks.verdict_deletions [TEST ...]`: for every kind of check in
common/plans/validate.py (each place a violation is recorded, the reach and clearance-work
refusals) and the execution report's overlap test (common/tracking/execution.py), a scratch
copy of the repository gets that one check deleted and the verdict's tests run on it with
`pytest -x`; a line per deletion names the first test that failed, or says NOT CAUGHT.
A deletion that no test catches is a check the suite does not pin (docs/architecture.md).
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TESTS = ["tests/test_dense_check.py", "tests/test_execution_verdict.py", "tests/test_edges.py"]
NOOP = "(lambda *a, **k: None)("


def deletions() -> list[tuple[str, str, int, str]]:
    """(name, file, line index, the line with the check deleted)."""
    out = []
    rel = "common/plans/validate.py"
    v = (ROOT / rel).read_text().splitlines(keepends=True)
    for i, line in enumerate(v):
        m = re.search(r'_add\(rep, dc, "([a-z_]+)"', line)
        if m:
            out.append((f"{rel}:{i + 1} {m.group(1)}", rel, i, line.replace("_add(", NOOP, 1)))
        inside_add = any("def _add(" in earlier for earlier in v[max(0, i - 8):i])
        if "rep.violations.append(Violation(" in line and not inside_add:
            kind = re.search(r'Violation\(\s*"([a-z_]+)"', line + v[i + 1])
            out.append((f"{rel}:{i + 1} {kind.group(1) if kind else 'violation'}", rel, i,
                        line.replace("rep.violations.append(", NOOP, 1)))
        if line.strip() == "_check_reach(plan, scenario)":
            out.append((f"{rel}:{i + 1} reach refusal", rel, i, line.replace(
                "_check_reach(plan, scenario)", "pass")))
        if line.strip() == "reason = clearance_work(scenario)":
            out.append((f"{rel}:{i + 1} clearance-work refusal", rel, i,
                        line.replace("clearance_work(scenario)", "None")))
    rel = "common/tracking/execution.py"
    for i, line in enumerate((ROOT / rel).read_text().splitlines(keepends=True)):
        if "hit = dist < self.radii[i] + self.radii[j]" in line:
            out.append((f"{rel}:{i + 1} overlap", rel, i, line.replace(
                "dist < self.radii[i] + self.radii[j]", "dist < -1.0")))
    return out


def caught_by(rel: str, index: int, new: str, tests: list[str]) -> str | None:
    with tempfile.TemporaryDirectory(prefix="mapp-deletion-") as tmp:
        copy = Path(tmp) / "repo"
        shutil.copytree(ROOT, copy, ignore=shutil.ignore_patterns(
            ".venv", ".git", "out", ".hypothesis", "__pycache__"))
        path = copy / rel
        lines = path.read_text().splitlines(keepends=True)
        lines[index] = new
        path.write_text("".join(lines))
        env = dict(os.environ, PYTHONPATH=str(copy))
        proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p",
                               "no:cacheprovider", *tests], cwd=copy, env=env,
                              capture_output=True, text=True, timeout=3600)
        failed = re.findall(r"^FAILED (\S+)", proc.stdout, re.M)
        return failed[0] if failed else None


def main(argv: list[str] | None = None) -> int:
    tests = (argv if argv is not None else sys.argv[1:]) or TESTS
    missed = 0
    for name, rel, index, new in deletions():
        test = caught_by(rel, index, new, tests)
        missed += test is None
        print(f"{name}: {'caught by ' + test if test else 'NOT CAUGHT'}", flush=True)
    return 1 if missed else 0


if __name__ == "__main__":
    raise SystemExit(main())
