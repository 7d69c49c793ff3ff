"""HTML pieces the report's modules share: a figure as an embedded PNG, a table."""

from __future__ import annotations

import base64
import html
import io

__all__ = ["png", "table"]


def png(fig):
    """A matplotlib figure as a ``data:`` URI (closed afterwards)."""
    from matplotlib import pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def table(header, rows):
    """An HTML table of a header and rows of cells (escaped)."""
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"
