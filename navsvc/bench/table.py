"""How every bench shows its result: a fixed-width table on stdout, the same figures as JSON."""

from __future__ import annotations

import json
from pathlib import Path


def print_table(headers: list[str], rows: list[list], file=None) -> None:
    """A plain fixed-width table on stdout."""
    cells = [[fmt(c) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h) for i, h in enumerate(headers)]
    line = "  ".join(h.rjust(w) for h, w in zip(headers, widths))
    print(line, file=file)
    print("  ".join("-" * w for w in widths), file=file)
    for r in cells:
        print("  ".join(c.rjust(w) for c, w in zip(r, widths)), file=file)


def fmt(c) -> str:
    if isinstance(c, float):
        return f"{c:.3g}" if abs(c) < 1000 else f"{c:,.0f}"
    if isinstance(c, (list, tuple)):
        return "/".join(fmt(x) for x in c)
    return str(c)


def write_json(path: str | None, result: dict) -> None:
    if path:
        Path(path).write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {path}")
