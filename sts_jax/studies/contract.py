"""The study contract: every study is ``run(cfg, config_path, progress, quick, plan) -> Output``.

A study computes everything first and returns its complete summary once, with the table of files that
render it (``{relative path: renderer}``); nothing is written while it runs. The writer
(:func:`sts_jax.report.write.write_run`) renders those files and ``summary.json`` into one staging folder and
swaps them in at once, so a study never owns a file on disk and ``summary.json`` has one owner: the study.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

from matplotlib.figure import Figure

from sts_jax.report import figures
from sts_jax.report import tables as report
from sts_jax.report.write import Renderer


class Output(NamedTuple):
    """What a study returns.

    Attributes:
        summary: The complete summary (what ``summary.json`` holds), wall times of the computation included.
        files: ``{relative path: renderer}`` of every other file of the run (tables, CSVs, figures).
        parts: The complete summaries of the studies a run is made of (the default job's ``paper`` and
            ``retuned``; written in their sub-folders), by name; empty for a single study.
    """

    summary: dict[str, Any]
    files: dict[str, Renderer]
    parts: dict[str, dict[str, Any]] = {}


def figure_file(fig: Figure) -> Renderer:
    """A renderer that saves an already drawn figure."""
    return lambda path: figures.save_figure(fig, path)


def text_file(text: str) -> Renderer:
    """A renderer that writes a text (Markdown) file."""
    return lambda path: report.write_text(path, text)


def csv_file(rows: list[dict]) -> Renderer:
    """A renderer that writes rows of dicts as CSV."""
    return lambda path: report.write_csv(path, rows)


def output(
    summary: dict[str, Any], tables_md: str, figs: Mapping[str, Figure], csvs: Mapping[str, list[dict]] | None = None
) -> Output:
    """The usual research-study output: ``tables.md``, figures (``name.png``) and CSV tables."""
    files: dict[str, Renderer] = {name: csv_file(rows) for name, rows in (csvs or {}).items()}
    files.update({name: figure_file(fig) for name, fig in figs.items()})
    files["tables.md"] = text_file(tables_md)
    return Output(summary, files)
