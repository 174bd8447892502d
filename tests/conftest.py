"""Shared test settings: where the reference data lives, and what a missing one means.

The reference data (real clouds, the LWA3 URDF, gold-labelled sentences, a demonstration) is not
in the repository. ``MANUALBOT_DATA`` names its folder; the default is ``<repo>/../shared/data``.
Tests that need it use :func:`require_data` (or the ``data_dir`` fixture, or the ``DATA`` path
with :func:`missing_reason` in a ``skipif``): without the data they skip with a reason that names
the path. Under CI (``CI`` set) such a skip is a failure, so CI never passes by skipping.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DATA_ENV = "MANUALBOT_DATA"
# Every data skip's reason starts with this; the CI hook below finds them by it.
MISSING_DATA = "reference data missing"


def data_root() -> Path:
    """The reference-data folder: ``$MANUALBOT_DATA``, else ``<repo>/../shared/data``."""
    configured = os.environ.get(DATA_ENV, "").strip()
    return Path(configured).expanduser().resolve() if configured else (REPO.parent / "shared" / "data").resolve()


DATA = data_root()


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false")


def missing_reason(path: Path) -> str:
    return f"{MISSING_DATA}: {path} (set {DATA_ENV} to the shared data folder)"


def require_data(*parts: str) -> Path:
    """``DATA / parts`` if it exists, else skip the test (fail it under CI) naming the path."""
    path = DATA.joinpath(*parts)
    if not path.exists():
        if in_ci():
            pytest.fail(missing_reason(path) + "; CI must run every data test", pytrace=False)
        pytest.skip(missing_reason(path))
    return path


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The reference-data folder (the test skips, or fails under CI, when it is missing)."""
    return require_data()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Iterator[None]:
    """Under CI, a test skipped for missing reference data counts as failed."""
    outcome = yield
    report = outcome.get_result()
    if not (in_ci() and report.skipped and isinstance(report.longrepr, tuple)):
        return
    reason = str(report.longrepr[2])
    if MISSING_DATA in reason or DATA_ENV in reason:
        report.outcome = "failed"
        report.longrepr = f"{reason} -- CI must run every data test"
