"""Shared by the benchmarks: where results go."""

from __future__ import annotations

import json
from pathlib import Path


def write_result(result: dict, out: str | Path) -> None:
    """Writes a benchmark's JSON and says where."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    print(f"wrote {out}")
