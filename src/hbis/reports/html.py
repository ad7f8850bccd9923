"""One self-contained ``index.html`` for a report folder.

:func:`write_index` writes a single page that opens from disk with no server and no network:
every figure is embedded as a base64 ``data:`` URI (so the page can be mailed or moved alone),
the tables come from the JSON-ready dicts the reports already build, and the command line that
made the report is shown at the top. All text is HTML-escaped.

Tables are given as ``(caption, data)`` pairs: a mapping is shown as a two-column
quantity/value table, a list of mappings as one row per item with a column per key (the union
of the keys, in order of appearance); values that are themselves mappings or lists are shown
as nested tables or comma-separated lists, so any JSON summary can be passed as it is.
"""

from __future__ import annotations

import base64
import datetime
import html
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

__all__ = ["Section", "write_index", "summary_tables", "render_table"]

_MIME = {".png": "image/png", ".svg": "image/svg+xml", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
         ".gif": "image/gif", ".webp": "image/webp"}

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 1.5em auto;
       max-width: 1400px; padding: 0 1em; color: #222; line-height: 1.4; }
h1 { margin-bottom: 0.2em; }
h2 { border-bottom: 2px solid #ccc; padding-bottom: 0.2em; margin-top: 2em; }
pre.command { background: #f4f4f4; border: 1px solid #ddd; padding: 0.6em; white-space: pre-wrap;
              word-break: break-all; }
p.meta { color: #666; font-size: 0.9em; margin-top: 0; }
nav ul { columns: 3; }
div.table { overflow-x: auto; margin: 0.5em 0 1.2em; }
table { border-collapse: collapse; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: left; vertical-align: top; }
th { background: #eee; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
table.nested { margin: 0; font-size: 1em; }
table.nested th, table.nested td { border-color: #e2e2e2; }
caption { caption-side: top; text-align: left; font-weight: bold; padding: 0.3em 0; }
figure { margin: 1em 0 2em; }
figure img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { color: #555; font-size: 0.9em; }
"""


@dataclass
class Section:
    """One ``<h2>`` block of the page.

    Attributes
    ----------
    title : str
    text : str
        A paragraph shown under the title (plain text, escaped).
    tables : sequence of (caption, data)
        ``data`` a mapping or a list of mappings (see the module docstring).
    figures : sequence of path
        Image files (PNG, SVG, JPEG): names inside the report folder, or paths (absolute or
        relative to the working directory).
    """

    title: str
    text: str = ""
    tables: Sequence[tuple[str, object]] = field(default_factory=list)
    figures: Sequence[str | os.PathLike] = field(default_factory=list)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _scalar(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return format(v, ".6g") if math.isfinite(v) else str(v)
    if _is_number(v):
        return str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_scalar(x) for x in v) + "]"
    if hasattr(v, "tolist") and callable(v.tolist):  # numpy scalars and arrays
        return _scalar(v.tolist())
    return str(v)


def _is_rows(v) -> bool:
    return isinstance(v, Sequence) and not isinstance(v, (str, bytes)) and len(v) > 0 and all(
        isinstance(x, Mapping) for x in v)


def _cell(v) -> str:
    """The HTML of one value: nested tables for mappings and lists of mappings."""
    if isinstance(v, Mapping):
        return render_table(v, nested=True) if v else "—"
    if _is_rows(v):
        return render_table(v, nested=True)
    if isinstance(v, Sequence) and not isinstance(v, (str, bytes)):
        return html.escape(", ".join(_scalar(x) for x in v)) if v else "—"
    if hasattr(v, "tolist") and callable(v.tolist):  # numpy arrays
        return _cell(v.tolist())
    return html.escape(_scalar(v))


def _td(v) -> str:
    cls = ' class="num"' if _is_number(v) else ""
    return f"<td{cls}>{_cell(v)}</td>"


def render_table(data, caption: str = "", nested: bool = False) -> str:
    """HTML ``<table>`` of a mapping (quantity | value) or of a list of mappings (one row each)."""
    cls = ' class="nested"' if nested else ""
    cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
    if isinstance(data, Mapping):
        rows = "".join(f"<tr><th>{html.escape(str(k))}</th>{_td(v)}</tr>" for k, v in data.items())
        head = "" if nested else "<tr><th>quantity</th><th>value</th></tr>"
        return f"<table{cls}>{cap}{head}{rows}</table>"
    data = list(data)
    columns: list[str] = []
    for row in data:
        columns.extend(k for k in row if k not in columns)
    head = "<tr>" + "".join(f"<th>{html.escape(str(c))}</th>" for c in columns) + "</tr>"
    body = "".join("<tr>" + "".join(_td(row.get(c)) if c in row else "<td></td>" for c in columns) + "</tr>"
                   for row in data)
    return f"<table{cls}>{cap}{head}{body}</table>"


def summary_tables(summary: Mapping, title: str = "summary", skip: Sequence[str] = ()) -> list[tuple[str, object]]:
    """Split a JSON summary into tables: its scalar and list-of-scalar entries in one table named
    ``title``, then one table per entry that is a mapping or a list of mappings (named by its key).
    Keys in ``skip`` are left out."""
    flat = {}
    tables: list[tuple[str, object]] = []
    for k, v in summary.items():
        if k in skip:
            continue
        if (isinstance(v, Mapping) and v) or _is_rows(v):
            tables.append((str(k), v))
        else:
            flat[k] = v
    return ([(title, flat)] if flat else []) + tables


def _img_src(path: Path, out_dir: Path, embed: bool) -> str:
    if embed:
        mime = _MIME.get(path.suffix.lower(), "application/octet-stream")
        return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"
    return quote(Path(os.path.relpath(path, out_dir)).as_posix())


def _slug(i: int, title: str) -> str:
    keep = "".join(c if c.isalnum() else "-" for c in title.lower()).strip("-")
    return f"s{i}-{keep}"[:60]


def write_index(out_dir: str | os.PathLike, title: str, command: str | None, sections: Sequence[Section], *,
                files: Sequence[str | os.PathLike] = (), embed: bool = True, name: str = "index.html") -> Path:
    """Write ``out_dir/index.html`` (or ``name``) and return its path.

    Parameters
    ----------
    out_dir : path
        The report folder; a figure is looked up inside it first, then as the path given
        (absolute, or relative to the working directory).
    title : str
        Page title and heading.
    command : str or None
        The command line that made the report (shown verbatim, escaped); ``None`` shows nothing.
    sections : sequence of Section
    files : sequence of path
        Other files of the folder to link (JSON, Markdown), by relative ``href``.
    embed : bool
        Embed every figure as a base64 ``data:`` URI (default: the page is self-contained);
        ``False`` refers to the image files by relative ``src``, for a smaller page that needs
        the folder beside it.
    """
    from hbis import __version__

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    esc = html.escape
    when = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
    parts = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             f"<title>{esc(title)}</title>", f"<style>{_CSS}</style>", "</head>", "<body>",
             f"<h1>{esc(title)}</h1>", f'<p class="meta">hbis {esc(str(__version__))} — written {esc(when)}</p>']
    if command:
        parts.append(f'<pre class="command"><code>{esc(command)}</code></pre>')
    if files:
        links = ", ".join(f'<a href="{esc(quote(Path(os.path.relpath(Path(f), out_dir)).as_posix()))}">'
                          f"{esc(Path(f).name)}</a>" for f in files)
        parts.append(f"<p>Files: {links}</p>")
    slugs = [_slug(i, s.title) for i, s in enumerate(sections)]
    if len(sections) > 1:
        parts.append("<nav><ul>" + "".join(f'<li><a href="#{sl}">{esc(s.title)}</a></li>'
                                           for sl, s in zip(slugs, sections)) + "</ul></nav>")
    for sl, s in zip(slugs, sections):
        parts.append(f'<section id="{sl}"><h2>{esc(s.title)}</h2>')
        if s.text:
            parts.append(f"<p>{esc(s.text)}</p>")
        for caption, data in s.tables:
            if data:
                parts.append(f'<div class="table">{render_table(data, caption)}</div>')
        for fig in s.figures:
            inside = out_dir / fig
            path = inside if inside.exists() else Path(fig)
            parts.append(f'<figure><img src="{esc(_img_src(path, out_dir, embed))}" alt="{esc(path.name)}">'
                         f"<figcaption>{esc(path.name)}</figcaption></figure>")
        parts.append("</section>")
    parts += ["</body>", "</html>", ""]
    index = out_dir / name
    index.write_text("\n".join(parts), encoding="utf-8")
    return index
