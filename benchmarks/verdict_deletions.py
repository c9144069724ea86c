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
TESTS = ["tests/test_dense_check.py", "tests/test_dense_check_diff_drive.py",
         "tests/test_execution_verdict.py", "tests/test_edges.py"]
NOOP = "(lambda *a, **k: None)("
# Parts of a check that record nothing themselves: (file, name, the code, the code without it).
PARTS = [
    ("common/plans/validate.py", "reverse heading offset",
     "err = _angle_error(d1[idx], heading - offset)", "err = _angle_error(d1[idx], heading)"),
    ("common/plans/validate.py", "turns in the headings",
     "turned = {name: t.angle for name, t in motions.turns}", "turned = {}"),
    ("common/plans/validate.py", "reverse speed bound",
     "return model.speeds(dc.direction if dc.direction in model.directions else FORWARD)",
     "return model.speeds(FORWARD)"),
]


def deletions() -> list[tuple[str, str, int, str]]:
    """(name, file, line index, the line with the check deleted)."""
    out = []
    rel = "common/plans/validate.py"
    v = (ROOT / rel).read_text().splitlines(keepends=True)
    for i, line in enumerate(v):
        m = re.search(r'_add\(rep, dc, "([a-z_]+)"', line)
        if m:
            out.append((f"{rel}:{i + 1} {m.group(1)}", rel, i, line.replace("_add(", NOOP, 1)))
        inside_add = _function_at(v, i) == "_add"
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
    for rel, name, code, without in PARTS:
        lines = (ROOT / rel).read_text().splitlines(keepends=True)
        found = [i for i, line in enumerate(lines) if code in line]
        assert len(found) == 1, f"{rel}: {code!r} found {len(found)} times"
        out.append((f"{rel}:{found[0] + 1} {name}", rel, found[0],
                    lines[found[0]].replace(code, without)))
    rel = "common/tracking/execution.py"
    for i, line in enumerate((ROOT / rel).read_text().splitlines(keepends=True)):
        if "hit = dist < self.radii[i] + self.radii[j]" in line:
            out.append((f"{rel}:{i + 1} overlap", rel, i, line.replace(
                "dist < self.radii[i] + self.radii[j]", "dist < -1.0")))
    return out


def _function_at(lines: list[str], index: int) -> str | None:
    """The name of the top-level function line `index` is in."""
    for line in reversed(lines[:index]):
        m = re.match(r"def (\w+)\(", line)
        if m:
            return m.group(1)
    return None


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
