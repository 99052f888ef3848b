"""The one-page, self-contained HTML flight report (figures embedded as base64 PNG)."""

from __future__ import annotations

import base64
from collections.abc import Sequence
from html import escape

STYLE = """
body { font-family: system-ui, sans-serif; max-width: 60em; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border-bottom: 1px solid #ddd; padding: 0.25em 1em; text-align: left; }
td { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1.5em 0; }
img { max-width: 100%; }
.note { color: #8a5a00; }
"""


def render_page(
    title: str,
    rows: Sequence[tuple[str, str]],
    notes: Sequence[str],
    figures: Sequence[tuple[str, bytes]],
) -> str:
    """HTML of the report: a title, notes, the summary table, then (caption, PNG) figures."""
    table = "\n".join(
        f"<tr><th>{escape(label)}</th><td>{escape(value)}</td></tr>" for label, value in rows
    )
    note_items = "\n".join(f'<p class="note">{escape(note)}</p>' for note in notes)
    images = "\n".join(
        f'<figure><img alt="{escape(caption)}" '
        f'src="data:image/png;base64,{base64.b64encode(png).decode("ascii")}">'
        f"<figcaption>{escape(caption)}</figcaption></figure>"
        for caption, png in figures
    )
    return f"""<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>{escape(title)}</title><style>{STYLE}</style></head>
<body>
<h1>{escape(title)}</h1>
{note_items}
<table id="summary">
{table}
</table>
{images}
</body>
</html>
"""
