"""What the HTML reports share: the Jinja2 environment, figures as inline images, numbers
as text.

Every image of a report is inline (a ``data:`` URI of a PNG or GIF), so one HTML file holds
everything and opens offline; the templates are in ``armsync/report/templates`` (``.j2``).
"""

from __future__ import annotations

import base64
import io
import math
from pathlib import Path

from armsync.errors import ArmsyncError

FIGURE_DPI = 96  # inline figures: sharp on a screen, a few hundred kB each
# Saved figures wider than this are scaled down when inlined (a report page is ~1100 px
# wide); thumbnails beside a table are this small.
MAX_WIDTH, THUMB_WIDTH = 1400, 300
MIME = {".png": "image/png", ".gif": "image/gif", ".svg": "image/svg+xml",
        ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}


def environment():
    """The Jinja2 environment of the report templates (autoescaping HTML)."""
    from jinja2 import Environment, PackageLoader, StrictUndefined, select_autoescape

    env = Environment(loader=PackageLoader("armsync", "report/templates"),
                      autoescape=select_autoescape(["html", "j2"]),
                      undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = number
    return env


def data_uri(data: bytes, mime: str) -> str:
    """``data`` as a ``data:`` URI (base64)."""
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def figure_uri(fig, *, dpi: float = FIGURE_DPI) -> str:
    """A matplotlib Figure rendered as PNG, as a ``data:`` URI."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return data_uri(buffer.getvalue(), "image/png")


def file_uri(path, *, max_width: int | None = None) -> str:
    """An image file (PNG, GIF, SVG, JPEG) as a ``data:`` URI. With ``max_width``, a PNG or
    JPEG is re-encoded as a PNG of at most 256 colours (plenty for a plot: its size drops
    about threefold), scaled down to ``max_width`` pixels where it is wider."""
    path = Path(path)
    mime = MIME.get(path.suffix.lower())
    if mime is None:
        raise ArmsyncError(f"{str(path)!r}: expected an image file ({', '.join(MIME)}), not "
                           f"{path.suffix or 'no suffix'!r}")
    if max_width is None or mime not in ("image/png", "image/jpeg"):
        return data_uri(path.read_bytes(), mime)
    from PIL import Image

    with Image.open(path) as image:
        image = image.convert("RGB")
    if image.width > max_width:
        height = max(1, round(image.height * max_width / image.width))
        image = image.resize((max_width, height), Image.LANCZOS)
    buffer = io.BytesIO()
    image.quantize(256).save(buffer, format="PNG", optimize=True)
    return data_uri(buffer.getvalue(), "image/png")


def number(value, digits: int = 4) -> str:
    """A number for a table: ``digits`` significant digits, integers as they are, None and
    non-finite values as "n/a"."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    try:
        value = float(value)
    except (TypeError, ValueError):
        return str(value)
    if not math.isfinite(value):
        return "n/a" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return f"{value:.{digits}g}"


def figure_entry(name: str, uri: str, caption: str = "") -> dict:
    """One figure of a report: ``{"name", "id", "src", "caption"}`` (``id`` an HTML
    anchor)."""
    anchor = "fig-" + "".join(c if c.isalnum() else "-" for c in name.lower())
    return dict(name=name, id=anchor, src=uri, caption=caption)
