"""Shared test set-up: where the real CMU motion capture is, and how to require it.

The clips are read in place from $REPLAY_MOCAP_DIR (the Makefile sets it to
../shared/mocap); they are never copied into the repository. A test that needs them
fails with a clear message in CI and is skipped elsewhere when they are missing.
"""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("REPLAY_MOCAP_DIR", str(ROOT.parent / "shared" / "mocap"))
MOCAP = Path(os.environ["REPLAY_MOCAP_DIR"])


def require_mocap(name: str = "") -> Path:
    """Path of a CMU clip (or the folder); fail in CI, skip elsewhere, when missing."""
    path = MOCAP / name
    if not path.exists():
        message = (
            f"CMU motion capture {path} not found: set REPLAY_MOCAP_DIR to the "
            f"folder with the clips (../shared/mocap from the repository root)"
        )
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    return path
