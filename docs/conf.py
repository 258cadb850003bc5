"""Sphinx configuration: the user guide (Markdown, through MyST) and the API reference (autodoc)."""

from __future__ import annotations

import os
import re
import sys

sys.path.insert(0, os.path.abspath(".."))  # the repository's packages, also without an install

from sb3_hiro.version import __version__

project = "sb3-hiro"
author = "sb3-hiro developers"
copyright = "sb3-hiro developers"
version = release = __version__

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.viewcode"]
source_suffix = {".md": "markdown"}
myst_heading_anchors = 3  # the pages' #section links
exclude_patterns = ["_build"]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
html_theme = "sphinx_rtd_theme"

_HEADING = re.compile(r"^\s*#{2,}\s+(.+?)\s*$")
_TABLE_RULE = re.compile(r"^\s*\|[-:| ]+\|\s*$")


def _cells(line: str) -> list[str]:
    cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
    return [cell if cell not in ("-", "") else "\\-" for cell in cells]


def markdown_sections_to_rst(lines: list[str]) -> list[str]:
    """A docstring's Markdown headings (``## Action Space``) and pipe tables as reST (a rubric, a list-table).

    The env docstrings follow Gymnasium's MuJoCo envs: their manual in Markdown sections and tables,
    which reST inside a docstring cannot hold as they are.
    """
    out: list[str] = []
    index = 0
    while index < len(lines):
        line = lines[index]
        heading = _HEADING.match(line)
        if heading:
            out += ["", f".. rubric:: {heading.group(1)}", ""]
            index += 1
        elif line.strip().startswith("|") and index + 1 < len(lines) and _TABLE_RULE.match(lines[index + 1]):
            rows = [_cells(line)]
            index += 2
            while index < len(lines) and lines[index].strip().startswith("|"):
                rows.append(_cells(lines[index]))
                index += 1
            out += ["", ".. list-table::", "   :header-rows: 1", ""]
            for row in rows:
                out += [f"   * - {row[0]}", *(f"     - {cell}" for cell in row[1:])]
            out.append("")
        else:
            out.append(line)
            index += 1
    return out


def _process_docstring(app, what, name, obj, options, lines: list[str]) -> None:
    lines[:] = markdown_sections_to_rst(lines)


def setup(app) -> None:
    app.connect("autodoc-process-docstring", _process_docstring)
