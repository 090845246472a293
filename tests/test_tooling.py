"""The development tools agree with the lock: pre-commit runs the ruff that make lint runs."""

import re

from conftest import ROOT


def locked(package: str) -> str:
    lock = (ROOT / "requirements.lock").read_text(encoding="utf-8")
    found = re.search(rf"^{package}==(\S+)", lock, re.MULTILINE)
    assert found, f"{package} is not in requirements.lock"
    return found.group(1)


def test_pre_commit_uses_the_locked_ruff():
    config = (ROOT / ".pre-commit-config.yaml").read_text(encoding="utf-8")
    rev = re.search(r"ruff-pre-commit\s+rev:\s*v(\S+)", config)
    assert rev, "no ruff-pre-commit rev in .pre-commit-config.yaml"
    assert rev.group(1) == locked("ruff"), (
        f".pre-commit-config.yaml runs ruff {rev.group(1)}, requirements.lock has "
        f"{locked('ruff')}: set the rev to the locked version"
    )
