"""Shared test fixtures: paths to the bundled and the shared datasets."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The shared datasets sit beside the checkout (``../shared/data``); ``HBIS_SHARED_DATA`` points
#: elsewhere (e.g. ``HBIS_SHARED_DATA=/nonexistent`` runs the suite as a checkout without them).
SHARED = Path(os.environ["HBIS_SHARED_DATA"]) if os.environ.get("HBIS_SHARED_DATA") else ROOT.parent / "shared" / "data"
DATA = ROOT / "data"
#: Twin test 09 bundled with the repository (``09.csv.gz``, ``09.json``, copied unchanged).
BUNDLED_TWIN = DATA / "augusta-twin"
#: The shared ``augusta-twin/truth.json`` restricted to test 09 (same format). Kept with the tests,
#: not in ``data/augusta-twin``, so that the bundled example identifies blind (its PROVENANCE.md).
BUNDLED_TWIN09_TRUTH = ROOT / "tests" / "data" / "augusta-twin-09-truth.json"


def shared_path(*parts: str) -> Path:
    """Path inside ``../shared/data``; skip the test if it is not there."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared dataset not available: {path}")
    return path


def twin09_path(*parts: str) -> Path:
    """For tests that need twin test 09 only: ``augusta-twin`` (the folder, ``09.json``,
    ``09.csv.gz`` or ``truth.json``) in ``../shared/data`` if it is there, else the bundled copy —
    a folder holding test 09 alone, and a ``truth.json`` whose ``tests`` hold ``"09"`` alone."""
    shared = SHARED.joinpath("augusta-twin", *parts)
    if shared.exists():
        return shared
    if parts == ("truth.json",):
        return BUNDLED_TWIN09_TRUTH
    if parts in ((), ("09.json",), ("09.csv.gz",)):
        return BUNDLED_TWIN.joinpath(*parts)
    raise ValueError(f"twin09_path: {parts} is not part of twin test 09; use shared_path")


@pytest.fixture
def twin_dir() -> Path:
    """The ``augusta-twin`` dataset (raw records + truth.json)."""
    return shared_path("augusta-twin")
