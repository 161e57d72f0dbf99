"""report.html of `jaxff design --html`: one self-contained file (optional extra `[report]`:
plotly). It holds the report's text (report.md's Markdown: headings, bullets, tables,
paragraphs), interactive 3-D figures (plotly, its JavaScript inlined once so that the file
opens offline) and the PNG figures embedded as data URIs.
"""

from __future__ import annotations

import base64
import html
import re

import numpy as np

_IMAGE = re.compile(r"^!\[(?P<alt>.*)\]\((?P<src>[^()\s]+)\)$")
_CODE = re.compile(r"`([^`]+)`")


def plotly():
    """The plotly package, or ImportError naming the extra."""
    try:
        import plotly.graph_objects as go  # pyright: ignore[reportMissingImports] (optional extra [report])
    except ImportError as e:
        raise ImportError('report.html needs plotly: pip install "jaxff[report]"') from e
    return go


def _inline(text: str) -> str:
    return _CODE.sub(r"<code>\1</code>", html.escape(text, quote=False))


def markdown_to_html(lines, images: dict[str, bytes]) -> str:
    """The Markdown subset of jaxff's report.md as HTML: `# `/`## ` headings, `- ` bullets,
    `|`-tables (the second row the rule), `![caption](name.png)` (the PNG from `images`
    inlined as a data URI) and paragraphs; text is escaped, `code` kept."""
    out: list[str] = []
    i = 0
    lines = list(lines)
    while i < len(lines):
        line = lines[i].rstrip()
        if not line:
            i += 1
            continue
        m = _IMAGE.match(line)
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            out.append(f"<h{level}>{_inline(line[level:].strip())}</h{level}>")
            i += 1
        elif m:
            src, alt = m["src"], m["alt"]
            if src in images:
                data = base64.b64encode(images[src]).decode("ascii")
                out.append(
                    f'<figure><img src="data:image/png;base64,{data}" alt="{html.escape(alt)}">'
                    f"<figcaption>{_inline(alt)} ({html.escape(src)})</figcaption></figure>"
                )
            i += 1
        elif line.startswith("- "):
            out.append("<ul>")
            while i < len(lines) and lines[i].startswith("- "):
                out.append(f"<li>{_inline(lines[i][2:].strip())}</li>")
                i += 1
            out.append("</ul>")
        elif line.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            body = [r for r in rows[1:] if not all(set(c) <= set("-: ") for c in r)]
            out.append("<table><thead><tr>" + "".join(f"<th>{_inline(c)}</th>" for c in rows[0]) + "</tr></thead>")
            out.append(
                "<tbody>"
                + "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in body)
                + "</tbody></table>"
            )
        else:
            para = [line.strip()]
            i += 1  # the first line is taken whatever it starts with: the loop always advances
            while i < len(lines) and lines[i].strip() and not lines[i].startswith(("#", "- ", "|", "![")):
                para.append(lines[i].strip())
                i += 1
            out.append(f"<p>{_inline(' '.join(para))}</p>")
    return "\n".join(out)


def _layout(title: str, scene: dict) -> dict:
    from ._style import COLORS

    return dict(title=title, scene=scene, height=600, margin=dict(l=0, r=0, t=70, b=0), colorway=list(COLORS))


def _scene(xlabel: str, ylabel: str, zlabel: str) -> dict:
    return dict(
        xaxis_title=xlabel,
        yaxis_title=ylabel,
        zaxis_title=zlabel,
        aspectmode="data",  # equal scale on the three axes
    )


def chief_figure(r_kkm, point: str, marks: dict[str, np.ndarray], title: str):
    """Plotly 3-D figure of the chief: `r_kkm` `(n, 3)` in 10³ km from the libration point
    `point` (e.g. "L1"); `marks` name → position (10³ km, same origin)."""
    go = plotly()
    r = np.asarray(r_kkm)
    fig = go.Figure()
    fig.add_trace(go.Scatter3d(x=r[:, 0], y=r[:, 1], z=r[:, 2], mode="lines", name="chief", line=dict(width=4)))
    for name, p in marks.items():
        fig.add_trace(
            go.Scatter3d(
                x=[p[0]],
                y=[p[1]],
                z=[p[2]],
                mode="markers",
                name=name,
                marker=dict(size=5, symbol="cross", color="black"),
            )
        )
    fig.update_layout(**_layout(title, _scene(f"x − x_{point} [10³ km]", "y [10³ km]", "z [10³ km]")))
    return fig


def relative_figure(rel_km, title: str, labels=None):
    """Plotly 3-D figure of deputies relative to the chief, `rel_km` `(n, nt, 3)` [km]; each
    start a marker, the chief at the origin."""
    from ._style import COLORS

    go = plotly()
    rel = np.asarray(rel_km)
    fig = go.Figure()
    for k, r in enumerate(rel):
        name = f"deputy {k + 1}" if labels is None else labels[k]
        col = COLORS[k % len(COLORS)]
        fig.add_trace(
            go.Scatter3d(x=r[:, 0], y=r[:, 1], z=r[:, 2], mode="lines", name=name, line=dict(width=4, color=col))
        )
        fig.add_trace(
            go.Scatter3d(
                x=r[:1, 0],
                y=r[:1, 1],
                z=r[:1, 2],
                mode="markers",
                name=f"{name} at t = 0",
                marker=dict(size=5, symbol="circle-open", color=col),
                showlegend=False,
            )
        )
    fig.add_trace(go.Scatter3d(x=[0], y=[0], z=[0], mode="markers", name="chief", marker=dict(size=5, color="black")))
    fig.update_layout(**_layout(title, _scene("ρx [km]", "ρy [km]", "ρz [km]")))
    return fig


_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
figure { margin: 1.5em 0; }
figure img { max-width: 100%; }
figcaption { color: #555; font-size: 0.9em; }
code { background: #f3f3f3; padding: 0 0.2em; }
"""


def report_html(title: str, lines, images: dict[str, bytes], figures) -> str:
    """The whole report.html: `lines` report.md's Markdown, `images` name → PNG bytes,
    `figures` plotly figures (plotly.js inlined with the first, so the file works offline)."""
    parts = []
    for k, fig in enumerate(figures):
        parts.append(
            fig.to_html(
                full_html=False, include_plotlyjs=(k == 0), div_id=f"jaxff-3d-{k}", config=dict(responsive=True)
            )
        )
    interactive = "\n".join(f'<div class="jaxff-3d">{p}</div>' for p in parts)
    lines = list(lines)
    # The interactive figures go before report.md's "## Figures" section (the PNGs).
    cut = next((k for k, line in enumerate(lines) if line.strip() == "## Figures"), len(lines))
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
        f"{markdown_to_html(lines[:cut], images)}\n"
        + (f"<h2>Interactive 3-D (drag to rotate, scroll to zoom)</h2>\n{interactive}\n" if parts else "")
        + f"{markdown_to_html(lines[cut:], images)}\n</body></html>\n"
    )
