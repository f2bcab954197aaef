"""A report as one structure (headings, paragraphs, figures, tables) rendered twice: to Markdown and to a
self-contained HTML page (images inlined), each escaped for its format.

Text is a str, a Code span, or a tuple of both: `Code` renders as `...` in Markdown and <code>...</code> in HTML.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path
from typing import NamedTuple, Union


class Code(NamedTuple):
    """Inline code: a path, a file name, an identifier."""

    text: str


Text = Union[str, Code, tuple]  # a tuple holds str and Code parts


class Heading(NamedTuple):
    text: Text
    level: int = 2  # 1: the title


class Paragraph(NamedTuple):
    text: Text


class Figure(NamedTuple):
    path: Path  # a PNG inside the report's directory
    caption: str


class Table(NamedTuple):
    header: list[Text]
    rows: list[list[Text]]


Block = Union[Heading, Paragraph, Figure, Table]


def _parts(text: Text) -> tuple:
    return text if isinstance(text, tuple) and not isinstance(text, Code) else (text,)  # a Code is a tuple too


def plain(text: Text) -> str:
    """The text without markup."""
    return "".join(p.text if isinstance(p, Code) else p for p in _parts(text))


def without_uniform_columns(table: Table, keep: tuple[int, ...] = (0,)) -> tuple[Table, list[tuple[Text, Text]]]:
    """(the table without its empty columns and, when it has several rows, those with one value in every row;
    [(header, value)] of the constant columns dropped). Columns in keep stay."""
    columns = list(zip(*table.rows)) if table.rows else [() for _ in table.header]
    stays, constants = [], []
    for j, (head, values) in enumerate(zip(table.header, columns)):
        if j in keep:
            stays.append(j)
        elif all(plain(v) == "" for v in values):
            continue
        elif len(values) > 1 and len({plain(v) for v in values}) == 1:
            constants.append((head, values[0]))
        else:
            stays.append(j)
    return Table([table.header[j] for j in stays], [[r[j] for j in stays] for r in table.rows]), constants


# What Markdown could read as markup: \ ` * < |; '_' at a word's edge (emphasis); ']' before '(' or '[' (a link);
# '[', '#' and '>' at a line's start (a link definition, heading, quote). Names like willow_garage stay as they are.
_MD_SPECIAL = re.compile(r"[\\`*<|]|(?<![A-Za-z0-9])_|_(?![A-Za-z0-9])|\](?=[(\[])|^[\[#>]", re.M)


def _md_text(text: Text, in_table: bool = False) -> str:
    out = []
    for p in _parts(text):
        if isinstance(p, Code):
            ticks = "`" * (max((len(t) for t in re.findall(r"`+", p.text)), default=0) + 1)
            pad = " " if p.text.startswith("`") or p.text.endswith("`") else ""
            code = f"{ticks}{pad}{p.text}{pad}{ticks}"
            out.append(code.replace("|", r"\|") if in_table else code)
        else:
            out.append(_MD_SPECIAL.sub(lambda m: "\\" + m.group(0), p))
    text = "".join(out)
    return " ".join(text.splitlines()) if in_table else text


def markdown(blocks: list[Block], root: Path) -> str:
    """The blocks as Markdown (GitHub flavour); figure paths relative to root."""
    out = []
    for b in blocks:
        if isinstance(b, Heading):
            out.append("#" * b.level + " " + _md_text(b.text))
        elif isinstance(b, Paragraph):
            out.append(_md_text(b.text))
        elif isinstance(b, Figure):
            caption = _md_text(b.caption)
            out.append(f"![{caption}]({Path(b.path).relative_to(root).as_posix()})\n\n*{caption}*")
        else:
            line = lambda cells: "| " + " | ".join(_md_text(c, in_table=True) for c in cells) + " |"
            out.append("\n".join([line(b.header), "|" + "---|" * len(b.header)] + [line(r) for r in b.rows]))
    return "\n\n".join(out) + "\n"


def _html_text(text: Text) -> str:
    return "".join(f"<code>{html.escape(p.text)}</code>" if isinstance(p, Code) else html.escape(p)
                   for p in _parts(text))


STYLE = ("body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}table{border-collapse:collapse;"
         "font-size:0.85em}td,th{border:1px solid #ccc;padding:2px 6px}th{background:#f3f3f3}img{max-width:100%}"
         "code{font-size:0.9em;background:#f3f3f3;padding:0 2px;word-break:break-all}")


def html_page(blocks: list[Block], title: str) -> str:
    """The blocks as one HTML page with its images inlined (base64 PNG)."""
    out = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
           f"<style>{STYLE}</style></head><body>"]
    for b in blocks:
        if isinstance(b, Heading):
            out.append(f"<h{b.level}>{_html_text(b.text)}</h{b.level}>")
        elif isinstance(b, Paragraph):
            out.append(f"<p>{_html_text(b.text)}</p>")
        elif isinstance(b, Figure):
            data = base64.b64encode(Path(b.path).read_bytes()).decode()
            out.append(f"<figure><img src='data:image/png;base64,{data}' alt='{html.escape(b.caption)}'>"
                       f"<figcaption>{html.escape(b.caption)}</figcaption></figure>")
        else:
            head = "".join(f"<th>{_html_text(h)}</th>" for h in b.header)
            body = "".join("<tr>" + "".join(f"<td>{_html_text(c)}</td>" for c in r) + "</tr>" for r in b.rows)
            out.append(f"<table><tr>{head}</tr>{body}</table>")
    return "\n".join(out + ["</body></html>"]) + "\n"
