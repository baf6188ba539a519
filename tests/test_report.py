"""report.html: self-contained, names every residual, figures exist, witnesses replay exactly,
every fault family isolated, for a nonlinear and a linear campaign alike (one replay path)."""

from __future__ import annotations

import base64
import dataclasses
import html as htmlmod
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from wcopt.cli import main
from wcopt.export import read_thresholds
from wcopt.report import family_isolation, witness_traces, write_report_html
from wcopt.runrecord import read_subproblems

DATA = Path(__file__).parent / "data"
PNG_SIG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def nl_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("report_nl")
    assert main(["run", str(DATA / "nl_tiny.yaml"), "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def lin_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("report_lin")
    assert main(["run", str(DATA / "tiny.yaml"), "--out", str(out), "--quiet"]) == 0
    return out


# a figure as _img writes it: the embedded PNG, then the note naming its file
_FIGURE = re.compile(r'<img[^>]*src="([^"]+)"[^>]*alt="([^"]*)"[^>]*></p>\s*'
                     r'<p class="note">Also written as <code>([^<]+)</code>')


def _check_html(out: Path, pngs):
    html = (out / "report.html").read_text(encoding="utf-8")
    assert not re.search(r"https?://", html), "report.html references a network resource"
    assert "<script src=" not in html.lower()
    assert not re.search(r"<link[^>]+href", html, re.I)
    imgs = re.findall(r'<img[^>]*src="([^"]+)"', html)
    assert len(imgs) == len(pngs)
    for src in imgs:
        if src.startswith("data:"):
            assert src.startswith("data:image/png;base64,")
            assert base64.b64decode(src.split(",", 1)[1]).startswith(PNG_SIG)
        else:
            assert (out / src).is_file()
    ts = read_thresholds(out / "thresholds.yaml")
    for r in ts.residuals:
        assert f">{r.residual}<" in html
    for name in pngs:
        assert (out / name).read_bytes().startswith(PNG_SIG), name
    # the files the HTML itself says it wrote: each exists, is a PNG, and is the figure embedded above it
    named = [htmlmod.unescape(n) for n in re.findall(r"Also written as <code>([^<]+)</code>", html)]
    assert sorted(named) == sorted(pngs) and len(set(named)) == len(named)
    figures = _FIGURE.findall(html)
    assert len(figures) == len(imgs) == len(named)
    for src, alt, name in figures:
        name = htmlmod.unescape(name)
        assert alt.strip(), f"{name}: figure without alt text"
        assert Path(name).name == name and name.endswith(".png"), name
        data = (out / name).read_bytes()
        assert data.startswith(PNG_SIG), name
        if src.startswith("data:"):
            assert base64.b64decode(src.split(",", 1)[1]) == data, f"{name} differs from the embedded figure"
        else:
            assert htmlmod.unescape(src) == name
    return html


@pytest.mark.parametrize("which", ["nl", "lin"])
def test_report(which, nl_out, lin_out):
    """Both campaigns run through one engine: the same figures, store and per-family isolation."""
    out = nl_out if which == "nl" else lin_out
    html = _check_html(out, ["margins.png", "witness_theta.png", "convergence.png"])
    assert "DIFFERENT" not in html and "identical" in html
    assert "subproblems marked done" in html and 'id="family-isolation"' in html
    kind = read_thresholds(out / "thresholds.yaml").provenance["model_kind"]
    assert kind == {"nl": "NonlinearModel", "lin": "LinearAdapter"}[which]
    assert f"Model kind: {kind}." in html


def test_report_skips_what_is_missing(lin_out, tmp_path):
    """A folder with thresholds.yaml alone: no convergence, store or family table, and it says so.

    Without run.json the run's model is not known: witnesses are not replayed (a path that
    thresholds.yaml names is data, never imported). With it, they are.
    """
    out = tmp_path / "alone"
    out.mkdir()
    shutil.copy(lin_out / "thresholds.yaml", out / "thresholds.yaml")
    write_report_html(out)
    html = _check_html(out, ["margins.png"])
    assert not (out / "convergence.png").exists() and not (out / "witness_theta.png").exists()
    assert "No <code>subproblems.json</code>" in html and "No <code>store.sqlite</code>" in html
    assert "witness replay skipped" in html and "run.json" in html
    assert "Per-family isolation needs" in html and 'id="family-isolation"' not in html
    shutil.copy(lin_out / "run.json", out / "run.json")
    html = write_report_html(out).read_text(encoding="utf-8")
    assert "DIFFERENT" not in html and "identical" in html and (out / "witness_theta.png").exists()


@pytest.mark.parametrize("which", ["nl", "lin"])
def test_witness_replay_is_exact(which, nl_out, lin_out):
    out = nl_out if which == "nl" else lin_out
    ts = read_thresholds(out / "thresholds.yaml")
    traces = witness_traces(ts)
    n_expected = sum(1 + (r.witness_detect is not None) for r in ts.residuals)
    assert len(traces) == n_expected
    for tr in traces:
        r = ts.residual(tr.residual)
        if tr.side == "false":
            assert float(np.max(tr.theta)) == r.j_false == tr.value, tr
        else:
            assert tr.replayed == r.j_detect == tr.value, tr
            t0, t1 = tr.window_s
            inwin = (tr.t >= t0 - 1e-9) & (tr.t <= t1 + 1e-9)
            assert float(tr.theta[inwin].min()) == tr.value
        w = r.witness_false if tr.side == "false" else r.witness_detect
        # the witness says when theta attains its bound (linear witnesses too: one engine)
        assert np.isfinite(w.time_s), (tr.residual, tr.side)
        k = int(np.argmin(np.abs(tr.t - w.time_s)))
        assert abs(tr.t[k] - w.time_s) < 1e-9 and tr.theta[k] == tr.value, (tr.residual, tr.side)
        assert tr.identical


def _family_rows(html: str) -> dict:
    """The per-family isolation table of report.html as {family: {column: cell text}}."""
    m = re.search(r'<div id="family-isolation">(.*?)</div>', html, re.S)
    assert m, "no per-family isolation table"
    head = [htmlmod.unescape(re.sub(r"<[^>]+>", "", c)) for c in re.findall(r"<th[^>]*>(.*?)</th>", m.group(1))]
    rows = {}
    for tr in re.findall(r"<tbody>(.*)</tbody>", m.group(1), re.S)[0].split("</tr>")[:-1]:
        cells = [htmlmod.unescape(re.sub(r"<[^>]+>", "", c)) for c in re.findall(r"<td[^>]*>(.*?)</td>", tr)]
        row = dict(zip(head, cells))
        assert row["family"] not in rows, f"two rows for {row['family']}"
        rows[row["family"]] = row
    return rows


def _expected_faults(campaign_file: Path) -> dict:
    """{family id: its fault, or "none"} from the campaign itself (wcopt.scenarios.expand)."""
    from wcopt.model import load_model
    from wcopt.scenarios import expand
    from wcopt.spec import load_campaign
    campaign = load_campaign(campaign_file)
    model = load_model(campaign.model, base=campaign_file.parent)
    families, _, _ = expand(campaign, model)
    return {f.id: "none" if f.column < 0 else model.faults[f.column] for f in families}


#: which -> (campaign file, number of families: fault-free + fault families and signs)
CAMPAIGNS = {"nl": ("nl_tiny.yaml", 3), "lin": ("tiny.yaml", 4)}


@pytest.mark.parametrize("which", ["nl", "lin"])
def test_family_isolation_table(which, nl_out, lin_out):
    """One row per family of the campaign, its fault expected, a fired pattern S-bar allows, and all OK."""
    out = nl_out if which == "nl" else lin_out
    campaign, n_families = CAMPAIGNS[which]
    html = (out / "report.html").read_text(encoding="utf-8")
    rows = _family_rows(html)
    sp = read_subproblems(out / "subproblems.json").entries
    families = list(dict.fromkeys(s.family for s in sp))
    expected = _expected_faults(DATA / campaign)
    assert list(rows) == families and set(families) == set(expected)
    assert sum("fault-free" in f for f in families) == 1 and len(families) == n_families
    ts = read_thresholds(out / "thresholds.yaml")
    names = [r.residual for r in ts.residuals]
    S = np.array(ts.designed)
    for fam, row in rows.items():
        assert row["expected"] == expected[fam], fam
        fired = set() if row["fired"] == "(none)" else set(row["fired"].split())
        assert fired <= set(names), fam
        if expected[fam] == "none":
            assert fired == set(), fam
        else:
            col = S[:, ts.faults.index(expected[fam])]
            assert {n for n, v in zip(names, col) if v == 1} <= fired, fam
            assert not fired & {n for n, v in zip(names, col) if v == 0}, fam
        assert row["isolated"] == expected[fam] and row["result"] == "OK", row
        k, n = map(int, row["points OK"].split("/"))
        assert k == n >= 1, row
        assert float(row["margin ratio"]) > 1, row
    assert "isolation wrong" not in html and "differ from their stored values" not in html


def _with_threshold(ts, residual: str, value: float):
    res = tuple(dataclasses.replace(r, threshold=value) if r.residual == residual else r for r in ts.residuals)
    return dataclasses.replace(ts, residuals=res)


@pytest.mark.parametrize("which", ["nl", "lin"])
def test_family_isolation_goes_wrong_with_wrong_thresholds(which, nl_out, lin_out):
    """A must-fire threshold above every theta loses the fault; one below J^f makes fault-free fire."""
    out = nl_out if which == "nl" else lin_out
    ts = read_thresholds(out / "thresholds.yaml")
    sp = read_subproblems(out / "subproblems.json").entries
    expected = _expected_faults(DATA / CAMPAIGNS[which][0])
    base = {f.family: f for f in family_isolation(ts, sp)}
    assert all(f.ok and f.n_correct == f.n_points and f.replay_identical for f in base.values())

    # r5 must fire for fs2 (the bias families) and not for fa: without it the bias signature matches no column
    r5 = ts.residual("r5")
    got = {f.family: f for f in family_isolation(_with_threshold(ts, "r5", 1e3 * r5.j_detect), sp)}
    for fam, f in got.items():
        if expected[fam] == "fs2":
            assert not f.ok and f.isolated != "fs2" and "r5" not in f.fired, f
            assert f.margin < 1 and f.n_correct == 0, f
        else:
            assert f.ok and f.fired == base[fam].fired, f

    # r7 below its fault-free J^f: the fault-free family raises an alarm
    r7 = ts.residual("r7")
    got = {f.family: f for f in family_isolation(_with_threshold(ts, "r7", 0.5 * r7.j_false), sp)}
    ff = [f for fam, f in got.items() if expected[fam] == "none"]
    assert len(ff) == 1 and not ff[0].ok and "r7" in ff[0].fired and ff[0].margin <= 0.5, ff


@pytest.mark.parametrize("which", ["nl", "lin"])
def test_report_shows_wrong_isolation(which, nl_out, lin_out, tmp_path):
    """report.html marks the family WRONG and says so in its notes."""
    from wcopt.export import write_thresholds
    src = nl_out if which == "nl" else lin_out
    out = tmp_path / "run"
    out.mkdir()
    shutil.copy(src / "subproblems.json", out / "subproblems.json")
    shutil.copy(src / "run.json", out / "run.json")        # names the campaign, hence the model
    ts = read_thresholds(src / "thresholds.yaml")
    write_thresholds(_with_threshold(ts, "r5", 1e3 * ts.residual("r5").j_detect), out / "thresholds.yaml")
    html = write_report_html(out).read_text(encoding="utf-8")
    rows = _family_rows(html)
    bias = [fam for fam, e in _expected_faults(DATA / CAMPAIGNS[which][0]).items() if e == "fs2"]
    assert len(bias) == {"nl": 1, "lin": 2}[which]                  # tiny.yaml: both signs
    assert [fam for fam, row in rows.items() if row["result"] == "WRONG"] == bias
    assert f"isolation wrong in {len(bias)} family(ies): {', '.join(bias)}" in html


@pytest.mark.parametrize("which", ["nl", "lin"])
def test_report_command_rebuilds(which, nl_out, lin_out, capsys):
    out = nl_out if which == "nl" else lin_out
    for name in ("report.html", "witness_theta.png", "convergence.png"):
        (out / name).unlink()
    assert main(["report", str(out)]) == 0
    for name in ("report.html", "witness_theta.png", "convergence.png"):
        assert (out / name).is_file(), name
    assert "report.html" in capsys.readouterr().out


def test_report_without_thresholds_exits_2(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "thresholds.yaml" in err[0]
    from wcopt.errors import SpecError
    with pytest.raises(SpecError):
        write_report_html(tmp_path)


CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"

# appended to a copy of report.html: records script errors and, once loaded,
# every image's decoded size, where --dump-dom shows them
_PROBE = """<script>
window.__errors = [];
window.addEventListener("error", e => window.__errors.push(String(e.message || e.type)), true);
window.addEventListener("load", () => {
  const imgs = Array.from(document.images).map(i => [i.getAttribute("alt") || "", i.naturalWidth, i.naturalHeight]);
  document.body.setAttribute("data-probe", JSON.stringify({imgs: imgs, errors: window.__errors}));
});
</script>"""


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="chromium not installed (apt-get install chromium)")
@pytest.mark.parametrize("which", ["nl", "lin"])
def test_report_opens_in_headless_chromium(which, nl_out, lin_out, tmp_path):
    """Chromium renders the report with no error, and decodes every figure it names."""
    out = nl_out if which == "nl" else lin_out
    page = tmp_path / "page"
    page.mkdir()
    for png in out.glob("*.png"):
        shutil.copy(png, page / png.name)
    html = (out / "report.html").read_text(encoding="utf-8")
    (page / "report.html").write_text(html.replace("</body>", _PROBE + "</body>"), encoding="utf-8")
    p = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                        "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=10000",
                        "--dump-dom", (page / "report.html").as_uri()],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "<h1>wcopt report" in p.stdout and "Provenance" in p.stdout
    m = re.search(r'data-probe="([^"]*)"', p.stdout)
    assert m, "the page's load event never fired"
    probe = json.loads(htmlmod.unescape(m.group(1)))
    assert probe["errors"] == []
    n_img = len(re.findall(r"<img", html))
    assert n_img >= 2 and len(probe["imgs"]) == n_img
    for alt, w, h in probe["imgs"]:
        assert w > 100 and h > 100, f"figure {alt!r} did not decode ({w}x{h})"


def test_html_states_the_verdict_on_the_models_reference_thresholds(tmp_path):
    from wcopt.contract import Scenario
    from wcopt.report import _summary_html
    from wcopt.thresholds import Witness, synthesize_thresholds
    sc = Scenario((), 1, 20.0, (5.0, 15.0))
    ts_of = lambda ref: synthesize_thresholds(   # noqa: E731
        ["r1", "r2"], ["mm", "mm"], [Witness("a", sc, 1.0, 1.0), Witness("a", sc, 6.0, 1.0)],
        [Witness("b", sc, 3.0, 6.0), Witness("b", sc, 45.0, 6.0)], ["f"], [[1], [1]],
        provenance={"model": {"reference_thresholds": ref}})
    bad = "".join(_summary_html(ts_of([2.0, 5.0]), tmp_path))
    assert "do not hold for r2 (J_th = 5 not in (6, 45])" in bad and "r1 (" not in bad
    assert "all lie in (J^f, J^d]" in "".join(_summary_html(ts_of([2.0, 7.0]), tmp_path))


def test_progress_shows_a_dash_for_a_bound_not_found_yet():
    from wcopt.worstcase import _report
    lines = []
    _report(lines.append, 1, 4, "x", {("r1", "false"): 0.5}, ["r1", "r2"])
    assert lines == ["[1/4] x | J^f/J^d r1 0.5/– r2 –/–"]


def test_a_folder_made_elsewhere_replays_only_with_a_named_campaign(lin_out, tmp_path, capsys):
    """run.json naming a campaign this user never ran: the report is written without replays, and says
    why on stderr too; --campaign names the campaign, and the replays are back, identical."""
    out = tmp_path / "theirs"
    shutil.copytree(lin_out, out)
    elsewhere = tmp_path / "elsewhere.yaml"             # the same campaign, under a path never run here
    elsewhere.write_text((DATA / "tiny.yaml").read_text().replace("../../models", str(DATA.parent.parent / "models")))
    info = json.loads((out / "run.json").read_text())
    (out / "run.json").write_text(json.dumps({**info, "campaign_file": str(elsewhere)}))
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    err = capsys.readouterr().err
    assert "the witnesses were not replayed" in err and "--campaign FILE" in err and str(elsewhere) in err
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "witness replay skipped" in html and "identical" not in html
    assert main(["report", str(out), "--campaign", str(elsewhere)]) == 0
    assert "not replayed" not in capsys.readouterr().err
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "identical" in html and "DIFFERENT" not in html


@pytest.fixture(scope="module")
def other_lin_out(tmp_path_factory):
    """Another run (the same campaign with --quick: another store hash)."""
    out = tmp_path_factory.mktemp("report_lin_quick")
    assert main(["run", str(DATA / "tiny.yaml"), "--out", str(out), "--quiet", "--quick", "--no-report"]) == 0
    return out


@pytest.mark.parametrize("swapped", ["subproblems.json", "thresholds.yaml", "run.json"])
def test_a_file_from_another_run_is_refused(lin_out, other_lin_out, tmp_path, capsys, swapped):
    """A run folder's files carry one store hash; one copied in from another run is refused, in one line."""
    out = tmp_path / "run"
    shutil.copytree(lin_out, out)
    (out / "report.html").unlink()
    shutil.copy(other_lin_out / swapped, out / swapped)
    capsys.readouterr()
    assert main(["report", str(out), "--campaign", str(DATA / "tiny.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "belongs to another run" in err and swapped in err, err
    assert not (out / "report.html").exists()


def test_an_untied_subproblems_list_of_an_older_wcopt_is_not_shown(lin_out, tmp_path):
    """The list form of before (no store hash) cannot be shown to be this run's: skipped, and said so."""
    out = tmp_path / "run"
    shutil.copytree(lin_out, out)
    entries = read_subproblems(out / "subproblems.json").entries
    (out / "subproblems.json").write_text(json.dumps([e.to_dict() for e in entries]))
    html = write_report_html(out, DATA / "tiny.yaml").read_text(encoding="utf-8")
    assert "without the run&#x27;s store hash" in html or "without the run's store hash" in html


def test_the_files_of_a_run_carry_the_stores_hash(lin_out):
    from wcopt.runrecord import tied_hashes
    from wcopt.store import EvaluationStore
    with EvaluationStore.open(lin_out / "store.sqlite", None, read_only=True) as store:
        h = store.header.campaign_hash
    assert tied_hashes(lin_out) == {"store.sqlite": h, "run.json": h, "thresholds.yaml": h, "subproblems.json": h}
