"""Terminal output of the CLI, in one place: consoles, tables and progress.

Rules (README "Command line conventions"):

- Results go to stdout; progress, warnings and errors to stderr.
- Tables never cut a name or a number. Columns of names and numbers never wrap and never
  shrink below their widest cell; only columns declared ``wrap`` (descriptions, metadata)
  wrap, folding a word longer than the column instead of cutting it. In a terminal narrower
  than such a table, multi-word headers go on several lines, then borders and padding go
  (one space between columns); if the free-text columns would still get fewer than 16
  characters, they are listed under the table (``name: column: text``); if the fixed columns
  alone are wider than the terminal, the lines run past the edge (the terminal wraps them)
  rather than lose characters.
- When stdout is not a terminal (a pipe, a file), tables are printed whole at their natural
  width and text lines are not wrapped — unless ``COLUMNS`` is set in the environment (a CI
  job, ``COLUMNS=80 rigpipe models | less``): then the output is laid out for that width by
  the same rules as a terminal, so nothing is truncated there either.
- Progress (rich) is shown on stderr only when stderr is a terminal and neither ``--quiet``
  nor ``--json`` was given: a pipe or a log file never receives control sequences.

rich is imported inside the functions: ``rigpipe --help`` need not load it for the tables.
"""
from __future__ import annotations

import os
import sys
from typing import Iterable, Sequence

__all__ = ["out_console", "err_console", "make_table", "print_table", "CliTable", "Steps"]

_PIPE_WIDTH = 1 << 16  # "no limit" for text lines printed to a pipe


def _unlimited(console) -> bool:
    """Output to a pipe or file with no width asked for (``COLUMNS`` unset): no width limit."""
    return not console.is_terminal and not os.environ.get("COLUMNS", "").strip().isdigit()


def out_console():
    """The stdout console: the terminal's (or ``COLUMNS``') width, else unwrapped lines."""
    from rich.console import Console

    con = Console()
    if _unlimited(con):
        con.soft_wrap = True
    return con


def err_console(quiet: bool = False):
    """The stderr console (warnings, notes); ``quiet`` silences it."""
    from rich.console import Console

    return Console(stderr=True, quiet=quiet)


def _cell_width(cell) -> int:
    from rich.text import Text

    text = Text.from_markup(cell) if isinstance(cell, str) else cell
    return max((Text(line).cell_len for line in text.plain.split("\n")), default=0)


class CliTable:
    """Headers and rows of a table, laid out by :func:`print_table` for the console at hand."""

    def __init__(self, headers, rows, wrap, right, key, table_kw):
        self.headers, self.rows, self.wrap, self.right, self.table_kw = headers, rows, wrap, right, table_kw
        self.key = headers.index(key) if key is not None else 0

    def build(self, *, drop_wrapping: bool = False, stack_headers: bool = False, compact: bool = False):
        """The rich Table; optionally without the wrapping columns, with multi-word headers of
        the fixed columns on one line per word, or compact (no borders, one space between columns)."""
        from rich import box
        from rich.table import Table

        kw = dict(self.table_kw)
        if compact:
            kw.update(box=box.SIMPLE_HEAD, padding=(0, 0), pad_edge=False, show_edge=False)
        t = Table(**kw)
        keep = [i for i, h in enumerate(self.headers) if not (drop_wrapping and h in self.wrap)]
        for i in keep:
            h = self.headers[i]
            justify = "right" if h in self.right else "left"
            if h in self.wrap:
                t.add_column(h, justify=justify, overflow="fold")
                continue
            cells = max((_cell_width(r[i]) for r in self.rows), default=0)
            words = h.split()
            if stack_headers and len(words) > 1 and max(map(_cell_width, words)) < _cell_width(h) \
                    and cells < _cell_width(h):
                h = "\n".join(words)
            t.add_column(h, justify=justify, no_wrap=True, overflow="fold", min_width=max(cells, _cell_width(h)))
        for r in self.rows:
            t.add_row(*(r[i] for i in keep))
        return t


def make_table(headers: Sequence[str], rows: Iterable[Sequence], *, wrap: Iterable[str] = (),
               right: Iterable[str] = (), key: str | None = None, **table_kw) -> CliTable:
    """A table whose name and number columns are never truncated (print it with :func:`print_table`).

    headers : column titles; rows : cells (str with rich markup, or rich renderables).
    wrap : headers of the columns that may wrap (free text such as descriptions);
    right : headers of right-justified columns (numbers).
    key : the column naming a row where the wrapping cells are listed under the table
        (narrow terminals); default the first.
    Other keyword arguments go to :class:`rich.table.Table` (box, padding, ...). The title is
    printed by :func:`print_table` as a line of its own, never wrapped into the table's width.
    """
    headers = list(headers)
    wrap, right = set(wrap), set(right)
    unknown = (wrap | right | ({key} if key else set())) - set(headers)
    if unknown:  # a typo would silently leave a column truncatable
        raise ValueError(f"make_table: no column(s) {sorted(unknown)}")
    return CliTable(headers, [list(r) for r in rows], wrap, right, key, table_kw)


def _natural_width(console, table) -> int:
    from rich.measure import Measurement

    return Measurement.get(console, console.options.update_width(_PIPE_WIDTH), table).maximum


MIN_WRAP_WIDTH = 16  # below this, wrapping columns are listed under the table instead


def print_table(console, table: CliTable, title: str | None = None) -> None:
    """Print ``table`` by the rules of this module (see the module docstring)."""
    if title:
        console.print(title, style="bold")  # wrapped to the width, unless unlimited (out_console)
    full = table.build()
    if _unlimited(console):  # a pipe or a file, no COLUMNS: the whole table at its natural width
        width = console.width
        console.width = max(width, _natural_width(console, full))
        try:
            console.print(full, crop=False, soft_wrap=False)
        finally:
            console.width = width
        return
    if _natural_width(console, full) <= console.width:
        console.print(full, crop=False, soft_wrap=False)
        return
    n_wrap = sum(h in table.wrap for h in table.headers)
    fixed = table.build(drop_wrapping=True, stack_headers=True)
    compact = _natural_width(console, fixed) + (3 + MIN_WRAP_WIDTH) * n_wrap > console.width
    if compact:  # borders and padding are what gives first
        fixed = table.build(drop_wrapping=True, stack_headers=True, compact=True)
    if n_wrap and _natural_width(console, fixed) + (1 + MIN_WRAP_WIDTH) * n_wrap > console.width:
        # too narrow for the free text beside the fixed columns: list it under the table
        console.print(fixed, crop=False, soft_wrap=False)
        idx = [i for i, h in enumerate(table.headers) if h in table.wrap]
        for r in table.rows:
            if any(r[i] for i in idx):
                console.print(f"{r[table.key]}: " + "; ".join(f"{table.headers[i]}: {r[i]}" for i in idx if r[i]))
        return
    console.print(table.build(stack_headers=True, compact=compact), crop=False, soft_wrap=False)


class Steps:
    """Progress of a command's slow steps, on stderr.

    ``with Steps(enabled) as steps: steps.step("reading run.mcap", total=n); steps.advance(k)``.
    Each :meth:`step` replaces the previous one (one line: spinner, description, bar when the
    total is known, amount, elapsed time); the line disappears at the end. Does nothing when
    not ``enabled`` (``--quiet``/``--json``) or when stderr is not a terminal.
    """

    def __init__(self, enabled: bool = True, console=None):
        self._console = console
        self.enabled = enabled
        self._prog = None
        self._task = None
        self._unit = ""

    def __enter__(self) -> "Steps":
        if not self.enabled:
            return self
        con = self._console or err_console()
        if not con.is_terminal:
            self.enabled = False
            return self
        from rich.progress import (BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn)

        # stdout written during a step stays on stdout unless it is the same terminal (then rich
        # prints it above the bar): results never move to stderr
        self._prog = Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
                              TextColumn("{task.fields[amount]}"), TimeElapsedColumn(), console=con,
                              transient=True, redirect_stdout=sys.stdout.isatty())
        self._prog.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._prog is not None:
            self._prog.stop()
            self._prog = None

    def step(self, description: str, total: float | None = None, unit: str = "") -> None:
        """Start a step; ``total`` (with ``unit``: "bytes", "%" or a noun) gives a bar, None a pulse."""
        if self._prog is None:
            return
        if self._task is not None:
            self._prog.remove_task(self._task)
        self._unit = unit
        self._task = self._prog.add_task(description, total=total, amount="")
        self.update(0, total)
        self._prog.refresh()  # drawn at once: a step shorter than the refresh period is still seen

    def update(self, done: float, total: float | None = None, description: str | None = None) -> None:
        """Set the amount done of the current step (and its total or description)."""
        if self._prog is None or self._task is None:
            return
        kw = {} if description is None else {"description": description}
        if total:
            kw["total"] = total
            if self._unit == "bytes":
                amount = f"{done / 1e6:.1f}/{total / 1e6:.1f} MB"
            elif self._unit == "%":
                amount = f"{100 * done / total:.0f} %"
            else:
                amount = f"{int(done)}/{int(total)} {self._unit}".rstrip()
        else:
            amount = ""
        self._prog.update(self._task, completed=done, amount=amount, **kw)

    def callback(self, prefix: str = ""):
        """A ``progress(stage: str)`` callback (e.g. for derive_store): each stage is a step."""
        return lambda stage: self.step(f"{prefix}{stage}")


def print_resonances(console, runup_metrics: dict | None, title: str = "") -> None:
    """The resonance table of a run-up (``metrics.json`` ``runup``, :mod:`rigpipe.runup`) and the
    sweep line, for ``derive`` and ``ingest``."""
    from rigpipe.runup import RESONANCE_COLUMNS, resonance_rows

    if not runup_metrics:
        return
    sw = runup_metrics["sweep"]
    console.print(f"run-up: {sw['direction']} {sw['speed_min_rpm']:.0f}–{sw['speed_max_rpm']:.0f} rpm at "
                  f"{sw['sweep_rate_rpm_s']:.1f} rpm/s, {sw['windows']} windows of "
                  f"{runup_metrics['settings']['revolutions']} rev (order resolution {sw['order_resolution']:.3g}, "
                  f"up to {sw['speed_change_per_window_rpm']['max']:.1f} rpm per window)")
    rows = resonance_rows(runup_metrics)
    if rows:
        print_table(console, make_table(RESONANCE_COLUMNS, rows, wrap=("note",), right=RESONANCE_COLUMNS[2:7]),
                    title=title or "resonances (peaks of the order cuts)")
    else:
        console.print("no resonance in the order cuts (no peak ≥ 3 dB above its baseline)")
    for n in runup_metrics.get("notes") or []:
        console.print(f"[yellow]run-up[/] {n}")
