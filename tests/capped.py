"""Run ``replay`` commands in a child process whose address space is capped.

For the tests of inputs that ask for huge allocations: under ``RLIMIT_AS`` an allocation
past the cap fails at once with ``MemoryError`` instead of swapping the machine, so a
test sees the difference between "refused before allocating" and "tried". The cap is
set before replay is imported; all the commands of one call share one child (one
start-up).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Enough for replay, numpy, scipy and a small headless render (measured: 1.2 GiB
#: suffices for ``replay frame`` at 64x64), far below what the refused inputs ask for.
CAP_MIB = 1536

_CHILD = r"""
import contextlib, io, json, resource, sys
cap = int(sys.argv[1]) * 2**20
resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
from replay.cli import main
results = []
for argv in json.loads(sys.argv[2]):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except BaseException as exc:  # what a user would see as a traceback
            code = f"{type(exc).__name__}: {exc}"
    results.append({"code": code, "out": out.getvalue(), "err": err.getvalue()})
print(json.dumps(results))
"""


def run_capped(*commands, cap_mib: int = CAP_MIB, timeout: float = 300, cwd=None) -> list[dict]:
    """Run each command (a list of arguments after ``replay``) under the memory cap.

    Returns per command ``{"code": exit status or "ExceptionName: message", "out",
    "err"}``.
    """
    argv = [[str(a) for a in command] for command in commands]
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, str(cap_mib), json.dumps(argv)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=cwd,
    )
    assert proc.returncode == 0, f"capped child failed: {proc.stderr[-2000:]}"
    return json.loads(proc.stdout.strip().splitlines()[-1])


def refused(result: dict, pattern: str) -> bool:
    """A clean one-line ``LimitError`` (exit 1) whose message matches ``pattern``."""
    import re

    err = result["err"].strip()
    return (
        result["code"] == 1
        and len(err.splitlines()) == 1
        and re.search(pattern, err) is not None
        and err.startswith("replay: error: ")
    )
