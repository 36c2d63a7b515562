"""The HTML pieces both reports are built of: the inline style sheet, escaping, the page,
a figure with its caption, a definition list and small formatters.
"""

from __future__ import annotations

from collections.abc import Iterable
from html import escape
from pathlib import Path

from takeapart.experiments.tables import (
    NA,
    finite,
)

CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 2em auto;
       max-width: 1100px; color: #222; line-height: 1.4; padding: 0 1em; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; }
h2 { font-size: 1.2em; margin-top: 1.8em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; }
th { background: #f3f3f3; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.paper { color: #666; font-style: italic; text-align: right; white-space: nowrap; }
tr.total td { font-weight: bold; background: #fafafa; }
.bad { color: #b00; font-weight: bold; }
.ok { color: #070; }
.default { color: #1f77b4; font-weight: bold; }
.gmm { color: #ff7f0e; font-weight: bold; }
dl.head { display: grid; grid-template-columns: max-content auto; gap: 0.15em 1em; }
dl.head dt { font-weight: bold; }
dl.head dd { margin: 0; }
figure { margin: 1.2em 0; }
figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.9em; color: #444; }
.howto { color: #555; font-size: 0.88em; }
"""


# -- small HTML pieces -----------------------------------------------------------------------
def _e(x) -> str:
    return escape(str(x), quote=True)


def _page(title: str, body: list[str]) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{_e(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + "\n</body>\n</html>\n"
    )


def _figure(png: Path, caption: str, howto: str, link: str | None = None) -> str:
    img = f'<img src="{_e(png.name)}" alt="{_e(caption)}">'
    if link:
        img = f'<a href="{_e(link)}">{img}</a>'
    return (
        f"<figure>{img}<figcaption>{_e(caption)}<br>"
        f'<span class="howto">How to read: {_e(howto)}</span></figcaption></figure>'
    )


def _dl(items: Iterable[tuple[str, str]]) -> str:
    """A definition list; values are HTML already (escape them first)."""
    return (
        '<dl class="head">' + "".join(f"<dt>{_e(k)}</dt><dd>{v}</dd>" for k, v in items) + "</dl>"
    )


def _count(x) -> str:
    if isinstance(x, bool) or x is None:
        return NA
    if isinstance(x, int):
        return str(x)
    if finite(x):
        return str(int(x)) if float(x).is_integer() else f"{float(x):.1f}"
    return NA


def _robot_name(r: str, index: int) -> str:
    """Table II's row label of a robot: "Robot <i> (<name>)", i counted in the table's order
    (the paper's Robot 1 and Robot 2 are the first and second of the cell's robots)."""
    return f"Robot {index + 1} ({r})" if r else ""


def _by_robot(items: list, key) -> list[tuple[str, list]]:
    groups: dict[str, list] = {}
    for it in items:
        groups.setdefault(str(key(it)), []).append(it)
    return sorted(groups.items())


# -- the run report --------------------------------------------------------------------------
