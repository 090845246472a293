"""Start-up time of the command line: ``replay --help`` and ``replay log info`` in a fresh
process, against the interpreter alone and the interpreter importing numpy.

Every command runs as a subprocess (what a user waits for), the four taking turns,
``--repeat`` times; the median and the best wall time of each are printed, and the
median CPU time (user + system) of the child, which a loaded machine inflates far less
than the wall time. Target
(issue 11): ``replay --help`` and ``replay log info`` <= 0.5 s. The CLI imports no
scipy, GL, Pillow or trimesh at start-up (tests/test_cli_render.py checks it); what is
left is Python, numpy and replay's own modules.

Run: ``.venv/bin/python benchmarks/bench_startup.py [--repeat 9]``
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REPLAY = [sys.executable, "-m", "replay"]
LOG = ROOT / "scenes" / "examples" / "continuous.rlog"


def commands() -> dict[str, list[str]]:
    return {
        "python -c pass": [sys.executable, "-c", "pass"],
        "python -c 'import numpy'": [sys.executable, "-c", "import numpy"],
        "replay --help": REPLAY + ["--help"],
        f"replay log info {LOG.name}": REPLAY + ["log", "info", str(LOG)],
    }


def cpu_seconds() -> float:
    """User + system CPU seconds of this process's finished children so far."""
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def time_commands(repeat: int) -> tuple[dict, dict]:
    """Wall and CPU seconds of each command, run ``repeat`` times taking turns."""
    cmds = commands()
    seconds: dict[str, list[float]] = {name: [] for name in cmds}
    cpu: dict[str, list[float]] = {name: [] for name in cmds}
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="0")
    for cmd in cmds.values():  # once each to fill the byte-code and file caches
        subprocess.run(cmd, check=True, capture_output=True, env=env)
    for _ in range(repeat):
        for name, cmd in cmds.items():
            start, used = time.perf_counter(), cpu_seconds()
            subprocess.run(cmd, check=True, capture_output=True, env=env)
            seconds[name].append(time.perf_counter() - start)
            cpu[name].append(cpu_seconds() - used)
    return seconds, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=9)
    args = parser.parse_args()
    seconds, cpu = time_commands(args.repeat)
    print(f"{args.repeat} runs each, taking turns; load average {os.getloadavg()[0]:.1f}")
    print(f"{'command':<38} {'median s':>9} {'best s':>8} {'CPU s':>7}")
    for name, values in seconds.items():
        med, best, used = statistics.median(values), min(values), statistics.median(cpu[name])
        print(f"{name:<38} {med:9.3f} {best:8.3f} {used:7.3f}")


if __name__ == "__main__":
    main()
