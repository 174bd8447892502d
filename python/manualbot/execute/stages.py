"""Stage records: every pipeline stage is timed and its outcome kept for the report."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from manualbot.errors import ManualbotError

Progress = Callable[[str], None]


@dataclass
class StageRecord:
    """One pipeline stage: ``status`` is ``ok``, ``failed`` or ``skipped``."""

    name: str
    status: str
    seconds: float = 0.0
    source: str = ""
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"stage": self.name, "status": self.status, "seconds": round(self.seconds, 4), "source": self.source, "message": self.message}


class Stage:
    """Times a stage and records its outcome. Only a :class:`ManualbotError` (bad input, a skill
    that failed, a check that did not pass) counts as a failed stage; anything else is a bug and
    propagates."""

    def __init__(self, name: str, records: list[StageRecord], progress: Progress | None) -> None:
        self.rec = StageRecord(name, "ok")
        self.records = records
        self.progress = progress

    def __enter__(self) -> StageRecord:
        self.t0 = time.perf_counter()
        if self.progress:
            self.progress(f"[{self.rec.name}] ...")
        return self.rec

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: Any) -> bool:
        self.rec.seconds = time.perf_counter() - self.t0
        if ev is not None and not isinstance(ev, ManualbotError):
            return False
        if ev is not None:
            self.rec.status = "failed"
            self.rec.message = f"{type(ev).__name__}: {ev}"
        self.records.append(self.rec)
        if self.progress:
            extra = f" ({self.rec.source})" if self.rec.source else ""
            msg = f": {self.rec.message}" if self.rec.message else ""
            self.progress(f"[{self.rec.name}] {self.rec.status} in {self.rec.seconds:.2f} s{extra}{msg}")
        return True


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _finite(o: Any) -> Any:
    """NaN and inf become null (strict JSON)."""
    if isinstance(o, float) and not np.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    return o


def to_json(d: dict[str, Any], indent: int | None = 2) -> str:
    """Strict JSON text of a result dict (numpy scalars and arrays converted, NaN -> null)."""
    return json.dumps(_finite(json.loads(json.dumps(d, default=_json_default))), indent=indent, allow_nan=False)


def print_progress(msg: str) -> None:
    """Progress lines on stderr."""
    print(msg, file=sys.stderr, flush=True)


__all__ = ["StageRecord", "Stage", "Progress", "to_json", "print_progress"]
