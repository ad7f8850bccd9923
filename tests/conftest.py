"""Shared test fixtures: paths to the bundled and the shared datasets."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The shared datasets sit beside the checkout (``../shared/data``).
SHARED = ROOT.parent / "shared" / "data"
DATA = ROOT / "data"


def shared_path(*parts: str) -> Path:
    """Path inside ``../shared/data``; skip the test if it is not there."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared dataset not available: {path}")
    return path


@pytest.fixture
def twin_dir() -> Path:
    """The ``augusta-twin`` dataset (raw records + truth.json)."""
    return shared_path("augusta-twin")
