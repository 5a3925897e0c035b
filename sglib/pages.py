"""What the site's pages show of an executed notebook (sglib.site stages them): math as
MathML, tables with numbers formatted once, figures with numbered captions and alt text.

Math is rendered to MathML at build time by ``latex2mathml`` (pure Python, pinned): the
pages need no script and fetch nothing, and Chromium, Firefox and Safari draw MathML Core
natively; a bundled MathJax would add megabytes of JavaScript to every copy of the site.
"""

from __future__ import annotations

import html
import math
import re
from pathlib import Path

from sglib.report.ledger import LEDGER_SECTION
from sglib.report.numbers import number

#: A table pandas rendered (``DataFrame._repr_html_``).
DATAFRAME = re.compile(r'(<table border="1" class="dataframe">)(.*?)(</table>)', re.S)
ROW = re.compile(r"<tr[^>]*>(.*?)</tr>", re.S)
CELL = re.compile(r"<td>(.*?)</td>", re.S)
HEADER = re.compile(r"<th>([^<]*_[^<]*)</th>")
LONG_HEADER = re.compile(r"(<th>)((?:[^<]|<wbr>)*[A-Za-z]{13,}(?:[^<]|<wbr>)*)</th>")
NUMERIC = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?|NaN|nan")
#: A cell of numbers in brackets or parentheses: ``[0.883912, 0.909631]``.
SEQUENCE = re.compile(r"[\[(]\s*[^\[\]()]+[\])]")
SAVED = re.compile(r"""figures\.(?:save|show)\([^)]*?['"]([\w.-]+)['"]""")
#: The landing page's figure: the paper's headline comparison (weighted F1 of the four
#: methods, Table "Per-class and weighted F1 scores") over every seed, drawn by notebook 13.
HEADLINE = (
    "13_seed_spread",
    "13",
    "The paper's headline comparison on this run's data: weighted F1 on the "
    "validation windows of Baseline (No Aug.), Baseline (Aug.), URL and PF, one point per seed, with the "
    "mean and its spread over seeds",
)


# --------------------------------------------------------------------------- math


def mathml(latex: str, display: str = "inline") -> str:
    """``latex`` as a MathML ``<math>`` element."""
    from latex2mathml.converter import convert

    return convert(latex.strip(), display=display)


def _visit_inline(translator, node) -> None:
    from docutils import nodes

    translator.body.append(mathml(node.astext()))
    raise nodes.SkipNode


def _visit_block(translator, node) -> None:
    from docutils import nodes
    from sphinx.util.math import get_node_equation_number

    translator.body.append(translator.starttag(node, "div", CLASS="math"))
    if node.get("number"):
        translator.body.append(f'<span class="eqno">({get_node_equation_number(translator, node)})</span>')
    translator.body.append(mathml(node.astext(), "block") + "</div>\n")
    raise nodes.SkipNode


def setup_math(app) -> None:
    """Register the ``mathml`` HTML math renderer (``html_math_renderer = "mathml"``)."""
    app.add_html_math_renderer("mathml", (_visit_inline, None), (_visit_block, None))


# --------------------------------------------------------------------------- tables


def _value(text: str) -> float | None:
    text = html.unescape(text).strip()
    return float(text) if NUMERIC.fullmatch(text) else None


def _integral(values: list[float | None]) -> bool:
    known = [v for v in values if v is not None and v == v]
    return bool(known) and all(v.is_integer() for v in known)


def _digits(values: list[float | None]) -> int:
    """Decimals for a column: three, or as many as give its smallest value three significant
    digits when every value is below 0.01 (cosine distances of 0.000254 and 0.000516)."""
    known = [abs(v) for v in values if v is not None and v == v and v != 0]
    if not known or max(known) >= 0.01:
        return 3
    return 2 - math.floor(math.log10(min(known)))


def _shown(value: float, integral: bool, digits: int = 3) -> str:
    return number(int(value) if integral and value == value else value, digits)


def _sequence(text: str) -> str:
    """``[0.883912, 0.909631]`` -> ``[0.884, 0.910]``; other text as it is."""
    if not SEQUENCE.fullmatch(text.strip()):
        return text
    parts = re.split(r"(,\s*)", text.strip()[1:-1])
    values = [_value(p) for p in parts[::2]]
    if any(v is None for v in values):
        return text
    integral = _integral(values)
    parts[::2] = [_shown(v, integral) for v in values]
    return text.strip()[0] + "".join(parts) + text.strip()[-1]


def _breakable(text: str) -> str:
    """Plain text that may break after an underscore (``integrated_gradients``)."""
    return text if "<" in text else text.replace("_", "_<wbr>")


def _halve(word: re.Match) -> str:
    half = len(word.group()) // 2
    return word.group()[:half] + "<wbr>" + word.group()[half:]


def _format_table(body: str) -> str:
    rows = [CELL.findall(r) for r in ROW.findall(body)]
    values = [[_value(c) for c in r] for r in rows]
    columns = max((len(r) for r in rows), default=0)
    by_column = [_integral([r[j] for r in values if j < len(r)]) for j in range(columns)]
    decimals = [_digits([r[j] for r in values if j < len(r)]) for j in range(columns)]
    by_row = [columns == 1 and _integral(r) for r in values]  # a one-column table lists one quantity a row
    at = iter(range(len(rows)))

    def row(match: re.Match) -> str:
        i, j = next(at), iter(range(columns))

        def cell(found: re.Match) -> str:
            k, text = next(j), found.group(1)
            value = values[i][k]
            if value is None:
                return f"<td>{_breakable(_sequence(text))}</td>"
            return f"<td>{_shown(value, by_column[k] or by_row[i], decimals[k])}</td>"

        return CELL.sub(cell, match.group(0))

    body = HEADER.sub(lambda m: "<th>" + _breakable(m.group(1)) + "</th>", body)
    body = LONG_HEADER.sub(lambda m: m.group(1) + re.sub(r"[A-Za-z]{13,}", _halve, m.group(2)) + "</th>", body)
    return ROW.sub(row, body)


def format_tables(page: str) -> str:
    """Every pandas table of an HTML output with its numbers through :func:`number`: a column
    of whole numbers (a row, in a one-column table) as integers (a count saved as 4031.0 reads
    4031), other numbers with three decimals (a column of small ones: :func:`_digits`), NaN as
    n/a; pandas printed six decimals, from which these are taken. A header or name may break
    after an underscore (``fidelity_plus_ci``), a long header word in its middle, so that wide
    tables fit the page."""
    return DATAFRAME.sub(lambda m: m.group(1) + _format_table(m.group(2)) + m.group(3), page)


# --------------------------------------------------------------------------- figures


def _plain(markdown: str) -> str:
    """Markdown as plain text (for alt text): no emphasis, code marks, math dollars or links."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", markdown)
    return re.sub(r"\s+", " ", re.sub(r"[`*$\\]", "", text)).strip()


def _title(markdown: str) -> str:
    """A figure's title from the Markdown cell before it: its heading, then the first sentence
    of its text without display math (``heading: sentence``)."""
    lines = [line.strip() for line in markdown.strip().splitlines()]
    heading = lines[0].lstrip("#").strip() if lines and lines[0].startswith("#") else ""
    text = " ".join(line for line in lines[1 if heading else 0 :] if line and not line.startswith("#"))
    text = re.sub(r"\$\$.*?\$\$", "", text).strip()  # display math is no title
    sentence = re.split(r"(?<=[.:;])\s", text, maxsplit=1)[0].rstrip(".:;") if text else ""
    return ": ".join(part for part in (heading, sentence) if part)


def caption_figures(notebook: dict, chapter: str, paper: dict[str, str] | None = None) -> dict:
    """The notebook with a numbered caption (``Figure 10.2``) and alt text on every figure
    output, as myst-nb reads them from cell metadata: the title of the Markdown cell before it,
    the figure's file, and the paper's figure it reproduces (``paper``: file stem -> name)."""
    paper, shown, markdown = paper or {}, 0, ""
    for cell in notebook["cells"]:
        source = "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]
        if cell["cell_type"] == "markdown":
            markdown = source
            continue
        if not any("image/png" in o.get("data", {}) for o in cell.get("outputs", [])):
            continue
        shown += 1
        name = next(iter(SAVED.findall(source)), None)
        title = _title(markdown) or (f"Figure {name}" if name else "A figure of this notebook")
        words = [title + "."]
        words += [f"File `figures/{name}`."] if name else []
        words += [f"The paper's {paper[name]}."] if name in paper else []
        cell["metadata"]["mystnb"] = {
            "figure": {
                "caption": f"**Figure {chapter}.{shown}.** " + " ".join(words),
                "name": f"figure-{chapter}-{shown}",
            },
            "image": {"alt": _plain(f"Figure {chapter}.{shown}: " + " ".join(words))},
        }
    return notebook


def headline(notebooks: dict[str, str], figures: Path, claims: Path | None = None) -> list[str]:
    """The landing page's first sections: the headline figure (:data:`HEADLINE`, when the run
    drew it) and what the ledger of the paper's claims says (the sentences of ``claims``,
    docs/claims.md, generated by :mod:`sglib.report.ledger` from the committed results), with a
    link to the whole ledger; nothing of the ledger when the page is absent."""
    name, chapter, caption = HEADLINE
    out = ["## The headline result", ""]
    if (figures / f"{name}.png").exists():
        where = f"[{chapter}](notebooks/{notebooks[chapter]}.ipynb)" if chapter in notebooks else chapter
        out += [
            f"```{{figure}} figures/{name}.png",
            f":alt: {caption}.",
            ":name: headline-figure",
            "",
            f"**Figure 0.1.** {caption} (notebook {where}, file `figures/{name}`).",
            "```",
            "",
        ]
    text = claims.read_text() if claims is not None and claims.is_file() else ""
    sentences = [line for line in text.partition(LEDGER_SECTION)[2].splitlines() if line.startswith("- ")]
    if sentences:
        out += [
            "## What sglib finds",
            "",
            *sentences,
            "",
            "Every comparison behind these sentences, with its effect, adjusted interval and n: "
            "[the ledger of the paper's claims](docs/claims.md).",
            "",
        ]
    return out


def format_outputs(notebook: dict) -> dict:
    """The notebook with every pandas table of its HTML outputs formatted (:func:`format_tables`)."""
    for cell in notebook["cells"]:
        for output in cell.get("outputs", []):
            data = output.get("data", {})
            if "text/html" in data:
                page = "".join(data["text/html"]) if isinstance(data["text/html"], list) else data["text/html"]
                data["text/html"] = format_tables(page)
    return notebook
