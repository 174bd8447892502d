"""Where the benches find the reference data: ``$MANUALBOT_DATA``, else ``<repo>/../shared/data``
(the same setting the tests read; see tests/conftest.py)."""

from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def data_root() -> Path:
    configured = os.environ.get("MANUALBOT_DATA", "").strip()
    return Path(configured).expanduser().resolve() if configured else (REPO.parent / "shared" / "data").resolve()
