"""CLI conventions (README "Command line conventions"): --version, usage mistakes are input
errors (exit 2, one line + the hint), --quiet/--json on every command, whole tables at 80
columns, progress on stderr only, and a light start-up."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from _foundation_util import ROOT, run_cli
from rigpipe.cli.main import main

# (argv, command path the hint must name). Every command and group, every kind of mistake.
USAGE_MISTAKES = [
    (["bogus"], "rigpipe"),                                           # unknown command
    (["--bogus"], "rigpipe"),                                         # unknown option of the root
    (["ingest"], "rigpipe ingest"),                                   # missing argument
    (["ingest", "x.mcap", "--bogus"], "rigpipe ingest"),              # unknown option
    (["ingest", "x.mcap", "--time"], "rigpipe ingest"),               # option without its value
    (["info"], "rigpipe info"),
    (["info", "x.mcap", "--harmonics", "3"], "rigpipe info"),
    (["derive", "s.rigpipe", "--harmonics", "abc"], "rigpipe derive"),  # bad value (int)
    (["derive", "s.rigpipe", "--cutoff-hz", "fast"], "rigpipe derive"),  # bad value (float)
    (["derive", "a", "b"], "rigpipe derive"),                         # extra argument
    (["compare", "rec.mcap"], "rigpipe compare"),                     # missing required --model
    (["compare", "rec.mcap", "--model"], "rigpipe compare"),
    (["sim", "bogus"], "rigpipe sim"),
    (["sim", "stiffness", "--method"], "rigpipe sim stiffness"),
    (["sim", "stiffness", "--pair", "p.toml", "--positions", "many"], "rigpipe sim stiffness"),
    (["sim", "run"], "rigpipe sim run"),
    (["sim", "run", "--model", "seed003_rig", "--speed-rpm", "abc"], "rigpipe sim run"),
    (["sim", "sweep", "--model", "seed003_rig", "--points", "1.5"], "rigpipe sim sweep"),
    (["synth", "--model", "seed003_rig", "--out", "o.mcap"], "rigpipe synth"),  # missing --duration
    (["synth", "--model", "seed003_rig", "--duration", "x", "--out", "o.mcap"], "rigpipe synth"),
    (["models", "extra"], "rigpipe models"),
    (["models", "--bogus"], "rigpipe models"),
    (["can", "bogus"], "rigpipe can"),
    (["can", "info"], "rigpipe can info"),
    (["can", "info", "x.blf", "--bitrate-kbps", "fast"], "rigpipe can info"),
    (["export"], "rigpipe export"),                                   # missing STORE
    (["export", "s.rigpipe", "--from", "soon"], "rigpipe export"),
    (["record"], "rigpipe record"),                                   # missing --interface
    (["record", "-i", "virtual", "-c", "x", "--interval", "fast"], "rigpipe record"),
]


@pytest.mark.parametrize("argv,path", USAGE_MISTAKES, ids=[" ".join(a) for a, _ in USAGE_MISTAKES])
def test_usage_mistake_is_an_input_error(argv, path, capsys):
    assert main(argv) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.splitlines()
    assert len(lines) == 2, cap.err
    assert lines[0].startswith("error: ") and len(lines[0]) > len("error: ") + 5
    assert lines[1] == f"try '{path} --help'"
    assert "internal error:" not in cap.err and "Traceback" not in cap.err


@pytest.mark.parametrize("argv", [[], ["sim"], ["can"], ["compare"]])
def test_no_arguments_shows_help_and_exits_2(argv, capsys):
    assert main(argv) == 2
    cap = capsys.readouterr()
    assert "Usage: rigpipe" in cap.out and "internal error:" not in cap.out + cap.err
    assert cap.err == ""


def test_usage_mistake_real_entry_point_piped():
    # the installed entry point, stdout and stderr pipes, an 80-column environment
    p = subprocess.run([sys.executable, "-c", "import sys; from rigpipe.cli.main import main; sys.exit(main())",
                        "derive", "s.rigpipe", "--harmonics", "abc"], capture_output=True, text=True, cwd=ROOT,
                       env={**os.environ, "COLUMNS": "80"}, timeout=120)
    assert p.returncode == 2 and p.stdout == ""
    lines = p.stderr.splitlines()
    assert len(lines) == 2 and lines[0].startswith("error: Invalid value for '--harmonics': ")
    assert lines[1] == "try 'rigpipe derive --help'"


@pytest.mark.parametrize("flag", ["--version", "-V"])
def test_version(flag):
    import tomllib

    import rigpipe

    p = run_cli(flag)
    assert p.returncode == 0 and p.stderr == ""
    assert p.stdout == f"rigpipe {rigpipe.__version__}\n"
    # one source of the version: the package metadata is read from rigpipe.__version__
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" in project["project"]["dynamic"] and "version" not in project["project"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "rigpipe.__version__"}


def test_exit_codes_of_commands_pass_through(monkeypatch, capsys):
    """typer.Exit(n) from a command keeps n (compare's 3); InputError -> 2; a bug -> 1 with one line."""
    import typer

    import rigpipe.cli.main as m
    from rigpipe.errors import InputError

    t = typer.Typer()

    @t.command("three")
    def three():
        raise typer.Exit(3)

    @t.command("bad")
    def bad():
        raise InputError("run.mcap: sensors[2].topic: missing")

    @t.command("bug")
    def bug():
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(m, "app", t)
    monkeypatch.delenv("RIGPIPE_DEBUG", raising=False)
    assert main(["three"]) == 3
    assert main(["bad"]) == 2
    assert capsys.readouterr().err == "error: run.mcap: sensors[2].topic: missing\n"
    assert main(["bug"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("internal error: ZeroDivisionError") and len(err.splitlines()) == 1


# ---------------------------------------------------------------- every command: --quiet, --json, tables
CARD = "seed003_rig"


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A virtual-rig recording (epoch device clock, as synth writes) and its derived store."""
    d = tmp_path_factory.mktemp("cli_conventions")
    assert main(["synth", "--model", CARD, "--duration", "0.3", "--seed", "11", "--speed-rpm", "937",
                 "--out", str(d / "r.mcap"), "--quiet"]) == 0
    assert main(["ingest", str(d / "r.mcap"), "--quiet"]) == 0
    return d


def _argv(name: str, d, tag: str) -> list[str]:
    rec, store = str(d / "r.mcap"), str(d / "r.rigpipe")
    return {
        "info": ["info", rec],
        "ingest": ["ingest", rec, "--out", str(d / f"ingest_{tag}.rigpipe")],  # a real ingest each time
        "derive": ["derive", store],
        "compare": ["compare", store, "--model", CARD, "--out", str(d / f"cmp_{tag}")],
        "models": ["models"],
        "synth": ["synth", "--model", CARD, "--duration", "0.05", "--out", str(d / f"syn_{tag}.mcap")],
        "sim stiffness": ["sim", "stiffness", "--pair", str(ROOT / "sims" / f"{CARD}.toml"), "--method", "contact-line"],
        "sim run": ["sim", "run", "--model", "seed002_automotive", "--speed-rpm", "1500", "--duration", "0.01"],
        "sim sweep": ["sim", "sweep", "--model", "seed002_automotive", "--from", "1800", "--to", "2400",
                      "--points", "3", "--workers", "1"],
        "sim modes": ["sim", "modes", "--model", "seed003_rig"],
        "sim map": ["sim", "map", "--model", "seed003_rig", "--vary", "tip_relief_um=0:30:2",
                    "--vary", "tip_relief_length_mm=3.1:9.7:2", "--workers", "1"],
        "sim optimise": ["sim", "optimise", "--model", "seed003_rig", "--method", "grid",
                         "--vary", "crowning_um=0:11.3:2", "--objective", "lste_pp", "--workers", "1"],
        "can info": ["can", "info", str(ROOT / "recordings" / "can_rig.blf")],
        "plot": ["plot", store, "te_m", "--out", str(d / f"plot_{tag}.png")],
        # python-can's in-process virtual bus; nobody sends, so the recording is 0 frames (a warning)
        "record": ["record", "--rig", str(ROOT / "recordings" / "can_rig.rig.toml"), "-i", "virtual",
                   "-c", f"cli_conventions_{tag}", "--out", str(d / f"rec_{tag}.mcap"), "--duration", "0.3",
                   "--force"],
        "export": ["export", store, "--to", "csv", "--channels", "te_m", "--out", str(d / f"exp_{tag}")],
        "campaign": ["campaign", rec, "--out", str(d / f"camp_{tag}"), "--workers", "1"],
    }[name]


COMMANDS = ["info", "ingest", "derive", "compare", "models", "synth", "sim stiffness", "sim run", "sim sweep",
            "sim modes", "sim map", "sim optimise", "can info", "record", "plot", "export", "campaign"]


def test_commands_list_is_complete():
    import typer.main

    from rigpipe.cli.main import app

    def leaves(cmd, prefix=()):
        subs = getattr(cmd, "commands", None)
        if not subs:
            return [" ".join(prefix)]
        return [x for n, c in subs.items() for x in leaves(c, prefix + (n,))]

    assert sorted(leaves(typer.main.get_command(app))) == sorted(COMMANDS)


def _ok(name: str, rc: int) -> bool:
    # compare exits 3 when a tolerance fails (a verdict, not an error); the rest must succeed
    return rc == 0 or (name == "compare" and rc == 3)


@pytest.mark.parametrize("name", COMMANDS)
def test_quiet_and_json_on_every_command(name, made, capsys, monkeypatch):
    # a terminal on stderr: progress would show there, so an empty stderr means the flag silenced it
    monkeypatch.setenv("TTY_COMPATIBLE", "1")
    monkeypatch.setenv("COLUMNS", "80")
    capsys.readouterr()
    rc = main(_argv(name, made, "q") + ["--quiet"])
    cap = capsys.readouterr()
    assert _ok(name, rc), cap.err
    assert cap.out == "" and cap.err == "", (cap.out, cap.err)
    rc = main(_argv(name, made, "j") + ["--json"])
    cap = capsys.readouterr()
    assert _ok(name, rc), cap.err
    assert cap.err == ""
    assert cap.out.endswith("\n") and cap.out.count("\n") == 1  # one JSON object on one line
    assert isinstance(json.loads(cap.out), dict)


def _plain(s: str) -> str:
    import re

    return re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", s)


def _cells(table, fixed: bool):
    from rich.text import Text

    for i, h in enumerate(table.headers):
        if (h in table.wrap) != fixed:
            for r in table.rows:
                yield h, Text.from_markup(r[i]).plain if isinstance(r[i], str) else str(r[i])


TABLE_COMMANDS = ["models", "info", "ingest", "derive", "sim stiffness", "sim run", "sim sweep", "sim modes",
                  "sim map", "sim optimise", "can info", "record", "campaign"]
MODES = ["piped", "piped-80", "terminal-80"]


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", TABLE_COMMANDS + ["compare"])
def test_tables_keep_names_and_numbers_whole(name, mode, made, capsys, monkeypatch):
    """piped: stdout not a terminal, COLUMNS unset -> every row whole on one line (natural width);
    piped-80 / terminal-80: laid out for 80 columns -> every name and number whole on one line."""
    if name == "compare" and mode != "piped-80":
        pytest.skip("compare's tables are checked in one mode only (the run is the slowest)")
    import rigpipe.cli.console as C

    made_tables = []
    real = C.make_table

    def spy(*a, **kw):
        t = real(*a, **kw)
        made_tables.append(t)
        return t

    monkeypatch.setattr(C, "make_table", spy)
    monkeypatch.delenv("FORCE_COLOR", raising=False)
    monkeypatch.setenv("TTY_COMPATIBLE", "1" if mode == "terminal-80" else "0")
    if mode == "piped":
        monkeypatch.delenv("COLUMNS", raising=False)
    else:
        monkeypatch.setenv("COLUMNS", "80")
    capsys.readouterr()
    rc = main(_argv(name, made, "t"))
    cap = capsys.readouterr()
    assert _ok(name, rc), cap.err
    assert made_tables, "the command printed no table through rigpipe.cli.console"
    out = _plain(cap.out)
    lines = out.splitlines()
    assert "…" not in out
    for t in made_tables:
        if mode == "piped":
            for r in t.rows:  # the whole row on one line, in order
                cells = [_cell_text(c) for c in r]
                assert any(_in_order(cells, ln) for ln in lines), (cells, out)
            continue
        for h, cell in _cells(t, fixed=True):
            # a name or number is on one line, whole (no ellipsis, no fold)
            assert cell == "" or any(cell in ln for ln in lines), (h, cell)
        for h, cell in _cells(t, fixed=False):
            words = [w for w in cell.split() if len(w) <= C.MIN_WRAP_WIDTH]  # longer words may fold
            assert all(any(w in ln for ln in lines) for w in words), (h, cell)
    if mode != "piped" and name == "models":  # fits 80 columns with the descriptions listed below
        assert max(len(ln) for ln in lines) <= 80, out
    if mode != "terminal-80":
        assert "\x1b" not in cap.out  # no control sequences into a pipe


def _cell_text(c) -> str:
    from rich.text import Text

    return Text.from_markup(c).plain if isinstance(c, str) else str(c)


def _in_order(cells, line: str) -> bool:
    pos = 0
    for c in cells:
        i = line.find(c, pos)
        if i < 0:
            return False
        pos = i + len(c)
    return True


def test_models_at_80_columns_lists_every_card_name(capsys, monkeypatch):
    """The issue's example: `rigpipe models` printed `seed000…` and `2.668e…` at 80 columns."""
    from rigpipe.dynamics.cards import list_cards

    assert main(["models", "--json"]) == 0
    cards = {c["name"]: c for c in json.loads(capsys.readouterr().out)["cards"]}
    assert sorted(cards) == sorted(list_cards())
    monkeypatch.setenv("COLUMNS", "80")
    for terminal in (False, True):
        monkeypatch.setenv("TTY_COMPATIBLE", "1" if terminal else "0")
        assert main(["models"]) == 0
        out = _plain(capsys.readouterr().out)
        rows = {ln.split()[0]: ln.split() for ln in out.splitlines() if ln.split() and ln.split()[0] in cards}
        rows.update({ln.split()[1]: ln.split()[1:] for ln in out.splitlines()
                     if len(ln.split()) > 1 and ln.split()[1] in cards})       # boxed: "│ name │ ..."
        assert sorted(rows) == sorted(cards), out                              # every name, whole
        for name, c in cards.items():
            op = c["operating_point"]
            toks = [t for t in rows[name] if t not in "│┃"]
            # speed and torque as the JSON has them (the display rounds to 6 significant digits, :g)
            assert f"{op['pinion_speed_rpm']:g}" in toks and f"{op['pinion_torque_Nm']:g}" in toks, (name, toks)


# ---------------------------------------------------------------- start-up
HEAVY = ("scipy", "pandas", "pyarrow", "rerun", "matplotlib", "numba", "cantools", "dask", "can", "asammdf")


@pytest.mark.parametrize("argv,also_absent", [
    (None, ("numpy", "rich")),                                  # import rigpipe.cli.main alone
    (["--help"], ("numpy",)),
    (["info", str(ROOT / "recordings" / "demo.mcap")], ()),
])
def test_start_up_imports_no_heavy_library(argv, also_absent):
    """`rigpipe --help` and `rigpipe info` stay light (README: start-up); the heavy libraries are
    imported by the commands that use them (derive: scipy, rerun; can: cantools; ...)."""
    run = "" if argv is None else (f"import contextlib, io\nwith contextlib.redirect_stdout(io.StringIO()):\n"
                                   f"    assert main({argv!r}) == 0\n")
    code = ("import sys, json\nfrom rigpipe.cli.main import main\n" + run +
            f"print(json.dumps(sorted(m for m in {HEAVY + also_absent!r} if m in sys.modules)))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout.splitlines()[-1]) == []


# ---------------------------------------------------------------- progress
def test_ingest_and_derive_show_each_step_on_a_terminal_only(made, capsys, monkeypatch):
    rec, store = str(made / "r.mcap"), str(made / "r.rigpipe")
    monkeypatch.setenv("COLUMNS", "80")
    monkeypatch.setenv("TTY_COMPATIBLE", "1")       # stderr is a terminal
    capsys.readouterr()
    assert main(["ingest", rec, "--force"]) == 0
    err = _plain(capsys.readouterr().err)
    for label in ("reading r.mcap", "cleaning and writing channels", "loading the measurement chain",
                  "deriving: encoders", "writing recording.rrd"):
        assert label in err, (label, err[-2000:])
    assert main(["derive", store]) == 0
    err = _plain(capsys.readouterr().err)
    for label in ("loading the measurement chain", "deriving: encoders", "writing recording.rrd"):
        assert label in err, label
    # stderr not a terminal (a log file, a CI pipe): no progress, no control sequences
    monkeypatch.setenv("TTY_COMPATIBLE", "0")
    assert main(["ingest", rec, "--force", "--no-derive"]) == 0
    cap = capsys.readouterr()
    assert "\x1b" not in cap.err and "reading" not in cap.err and "cleaning" not in cap.err
