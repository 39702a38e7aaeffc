"""One HTML page as a string: no scripts, no network, figures inlined as ``data:`` URIs.

>>> html = document("a < b", "<p>" + escape("x & y") + "</p>" + img(b"\\x89PNG", "fig"), css="p{}")
>>> html.startswith('<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>a &lt; b</title>')
True
>>> 'src="data:image/png;base64,iVBORw=="' in html and "x &amp; y" in html
True
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path
from typing import Any

from dq_datasets.atomic import atomic_write_text

__all__ = ["BASE_CSS", "document", "escape", "figure_png", "img", "write_html"]

#: The rules every DQ page shares (pages add their own after these).
BASE_CSS = """body{font-family:system-ui,-apple-system,Segoe UI,sans-serif}
table{border-collapse:collapse}td,th{border:1px solid #ddd}th{background:#f4f4f4}img{max-width:100%}
"""


def escape(value: Any) -> str:
    """``str(value)`` with ``& < > " '`` escaped for text and attribute values."""
    return html.escape(str(value), quote=True)


def figure_png(fig: Any, *, dpi: int = 80) -> bytes:
    """A matplotlib figure as PNG bytes; the figure is closed."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def img(png: bytes | str, alt: str) -> str:
    """An ``<img>`` holding ``png`` (bytes, or already base64 text) as a ``data:`` URI."""
    b64 = png if isinstance(png, str) else base64.b64encode(png).decode("ascii")
    return f'<img alt="{escape(alt)}" src="data:image/png;base64,{b64}">'


def document(title: str, body: str, css: str = "") -> str:
    """The whole page: ``BASE_CSS`` then ``css`` inline, ``title`` escaped, ``body`` as given."""
    return (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{escape(title)}</title>'
            f"<style>{BASE_CSS}{css}</style></head><body>{body}</body></html>")


def write_html(path: str | Path, page: str) -> Path:
    """Write ``page`` to ``path`` as UTF-8, atomically; returns ``path``."""
    return atomic_write_text(path, page)
