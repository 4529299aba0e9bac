"""What the benchmark scripts share: result rows and their text table."""

from __future__ import annotations

from typing import Any


def row(name: str, value: float, unit: str, peer: str, peer_value: float) -> dict[str, Any]:
    """One benchmark result beside its peer (values to 6 significant figures)."""
    return {"name": name, "value": float(f"{value:.6g}"), "unit": unit, "peer": peer,
            "peer_value": float(f"{peer_value:.6g}")}


def format_table(rows: list[dict[str, Any]]) -> str:
    """Rows as a text table with the ratio value / peer value."""
    width = max(len(r["name"]) for r in rows)
    peer_width = max(len(r["peer"]) for r in rows)
    lines = [f"{'benchmark':<{width}}  {'value':>12}  {'unit':<9} {'peer':<{peer_width}} "
             f"{'peer value':>12}  {'ratio':>7}"]
    for r in rows:
        ratio = r["value"] / r["peer_value"] if r["peer_value"] else float("nan")
        lines.append(f"{r['name']:<{width}}  {r['value']:>12.5g}  {r['unit']:<9} "
                     f"{r['peer']:<{peer_width}} {r['peer_value']:>12.5g}  {ratio:>7.3g}")
    return "\n".join(lines)
