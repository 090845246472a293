"""Write scenes/examples/jupedsim_bottleneck.sqlite: a real JuPedSim run.

The bottleneck scenario the tests simulate (tests/jupedsim_runs.py): 40 agents in a
corridor that narrows to a 0.8 m door, so they queue. JuPedSim's own
SqliteTrajectoryWriter writes the file (schema version 2, 10 frames a second). Needs
the test extra (`pip install jupedsim`). Run: .venv/bin/python scenes/examples/make_jupedsim.py
"""

import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "tests"))

from jupedsim_runs import run_scenario  # noqa: E402


def main() -> Path:
    target = HERE / "jupedsim_bottleneck.sqlite"
    with tempfile.TemporaryDirectory() as tmp:
        run = run_scenario("bottleneck", Path(tmp))
        shutil.copyfile(run.path, target)
    print(f"wrote {target} ({run.frames_written} frames, {run.agents} agents)")
    return target


if __name__ == "__main__":
    main()
