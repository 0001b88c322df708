"""A tiny table printer for benchmark results."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Table:
    title: str
    columns: list[str]
    rows: list[list] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def add(self, *row) -> None:
        self.rows.append(list(row))

    def render(self) -> str:
        def fmt(v) -> str:
            if isinstance(v, float):
                return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
            return str(v)

        cells = [[fmt(v) for v in r] for r in self.rows]
        widths = [max(len(c), *(len(r[i]) for r in cells)) if cells else len(c)
                  for i, c in enumerate(self.columns)]
        line = " | ".join(c.ljust(w) for c, w in zip(self.columns, widths, strict=True))
        out = [f"## {self.title}", "", line, "-|-".join("-" * w for w in widths)]
        out += [" | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in cells]
        out += [f"  {n}" for n in self.notes]
        return "\n".join(out) + "\n"
