"""One verdict over every judged table, the same in every output, and exit code 3 (issue 11 §3).

The defect: the verdict counted only the first table (measured vs simulated), so a failed
row of the effect table (``LOA acc. RMS … FAIL`` on the bundled seed 003 pair) left the
summary at ``2 pass, 0 fail``, a green report header and exit code 0. Here the failures are
put in the *other* tables only, and every output is read back from what was written.
"""
from __future__ import annotations

import json
import re

import pytest

from rigpipe.cli.main import main as rigpipe_main
from rigpipe.compare.table import Tolerance, comparison_markdown, effect_rows

from test_compare_report import synthetic_comparison
from test_compare_rerun import _read


def _effects_only_failure():
    """Seed 003's numbers; this recording's rows all pass; one effect row fails.

    By hand (tolerance 10 pp): crest factor (2.1/2.2 − 1) − (1.6/1.5 − 1) = −4.55 − 6.67
    = −11.2 pp → FAIL; RMS −2.1, p2p −7.0, kurtosis −0.7 pp → pass.
    """
    return synthetic_comparison()


def _baseline_only_failure():
    """The baseline's RMS against a ratio band it misses (15.96/4.46 = 3.58 > 3), effects at
    a 20 pp tolerance (all within: |−11.2| pp is the largest)."""
    c = synthetic_comparison()
    for r in c.baseline.rows:
        if r.metric == "rms":
            r.tolerance = Tolerance(ratio=(0.2, 3.0))
    c.effects = effect_rows(c.rows, c.baseline.rows, tolerance_pp=20.0)
    return c


def _all_pass():
    c = synthetic_comparison()
    c.effects = effect_rows(c.rows, c.baseline.rows, tolerance_pp=20.0)
    return c


CASES = {
    # name: (builder, expected (pass, fail), failing table, words of the failure line)
    "effects": (_effects_only_failure, (7, 1), "effects", ("effect of the change", "crest factor", "-11.2 pp")),
    "baseline": (_baseline_only_failure, (7, 1), "baseline_metrics",
                 ("baseline: measured vs simulated", "RMS", "15.96", "ratio 0.2–3")),
    "none": (_all_pass, (8, 0), None, ()),
}


@pytest.mark.parametrize("case", list(CASES))
def test_verdict_counts_every_table(case):
    build, (n_pass, n_fail), table, words = CASES[case]
    c = build()
    # the first table alone passes in every case: that is what the old verdict looked at
    assert all(r.passed in (True, None) for r in c.rows)
    v = c.verdict
    assert (v["pass"], v["fail"], v["judged"]) == (n_pass, n_fail, n_pass + n_fail)
    assert v["ok"] is (n_fail == 0) and v["exit_code"] == (3 if n_fail else 0)
    assert sum(t["fail"] for t in v["tables"].values()) == n_fail
    if table:
        assert v["tables"][table]["fail"] == 1 and len(v["failed"]) == 1
        for w in words:
            assert w in v["failed"][0], (w, v["failed"][0])
    else:
        assert v["failed"] == []


@pytest.mark.parametrize("case", list(CASES))
def test_cli_verdict_is_the_same_everywhere_and_sets_the_exit_code(case, tmp_path, monkeypatch, capsys):
    """Terminal (80 columns, piped), --json, comparison.json, the HTML header and the Rerun
    document all give one verdict; exit 3 iff a row failed, after every output was written."""
    import rigpipe.compare_api as run

    build, (n_pass, n_fail), table, words = CASES[case]

    def fake_compare(rec_or_store, model, baseline=None, out=None, **kw):
        c = build()
        run.write_outputs(c, out)
        return c

    monkeypatch.setattr(run, "compare", fake_compare)
    monkeypatch.setenv("COLUMNS", "80")
    want_rc = 3 if n_fail else 0
    for as_json in (False, True):
        out = tmp_path / f"out_{as_json}"
        rc = rigpipe_main(["compare", "rec.rigpipe", "--model", "seed003_rig", "--out", str(out)]
                          + (["--json"] if as_json else []))
        cap = capsys.readouterr()
        assert rc == want_rc, (rc, cap.err)
        for f in ("comparison.json", "report.html", "compare.rrd"):      # all written before exit 3
            assert (out / f).stat().st_size > 0, f
        stored = json.loads((out / "comparison.json").read_text())["verdict"]
        assert (stored["pass"], stored["fail"]) == (n_pass, n_fail)
        if as_json:
            assert json.loads(cap.out)["verdict"] == stored
        else:
            text = " ".join(cap.out.split())                              # rich may wrap at 80 columns
            head = (f"FAIL: {n_fail} of {n_pass + n_fail} judged rows" if n_fail
                    else f"PASS: all {n_pass} judged rows within tolerance")
            assert head in text, text[-800:]
            assert ("FAIL effect of" in text or "FAIL baseline" in text) == bool(n_fail)
            assert f"{n_pass} pass" not in text                            # not the old per-table line
        html = (out / "report.html").read_text()
        m = re.search(r"judged rows within tolerance<b>(\d+) / (\d+)</b></div>", html)
        assert m and (int(m.group(1)), int(m.group(2))) == (n_pass, n_pass + n_fail)
        assert ('class="verdict bad"' in html) == bool(n_fail) and f"exit code {want_rc}" in html
        for w in words:
            assert w in html, w
        _, chunks = _read(out / "compare.rrd")
        md = chunks["/metrics"][0].to_record_batch()
        doc = str(md.column([n for n in md.schema.names if "TextDocument:text" in n][0]).to_pylist())
        assert ("FAIL:" in doc) == bool(n_fail)
        assert (f"{n_fail} of {n_pass + n_fail} judged rows" if n_fail else f"all {n_pass} judged rows") in doc
        assert doc.count("- FAIL ") == n_fail


def test_markdown_lists_the_baseline_table():
    c = _baseline_only_failure()
    md = comparison_markdown(c)
    assert "## Baseline: measured vs simulated" in md and "## Verdict" in md
    assert md.index("## Verdict") < md.index("## Effect of the change")


def test_help_documents_the_exit_codes(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")
    assert rigpipe_main(["compare", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for w in ("Exit codes", "3 = at least one tolerance failed", "2 = input error", "1 = internal error"):
        assert w in text, w


def test_a_tolerance_without_a_verdict_is_undecided_not_a_pass():
    """simulated 0 against a ratio band: no verdict possible -> counted 'undecided', named in the
    summary, neither a pass nor a failure (exit 0 unless something failed)."""
    from rigpipe.compare.table import MetricRow, verdict_summary

    c = _all_pass()
    c.rows.append(MetricRow("loa_acc", "h2_amp", "m/s^2", 0.5, 0.0, Tolerance(ratio=(0.5, 2.0))))
    v = c.verdict
    assert (v["pass"], v["fail"], v["undecided"], v["exit_code"]) == (8, 0, 1, 0)
    assert "1 with a tolerance but no verdict" in verdict_summary(v)
