"""report.html: self-contained, names every residual, figures exist, witnesses replay exactly."""

from __future__ import annotations

import base64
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
from wcopt.report import witness_traces, write_report_html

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
    return html


def test_nonlinear_report(nl_out):
    html = _check_html(nl_out, ["margins.png", "witness_theta.png", "convergence.png"])
    assert "DIFFERENT" not in html and "identical" in html
    assert "subproblems marked done" in html


def test_linear_report_skips_what_is_missing(lin_out):
    html = _check_html(lin_out, ["margins.png", "witness_theta.png"])
    assert not (lin_out / "convergence.png").exists()
    assert "No <code>subproblems.json</code>" in html and "No <code>store.sqlite</code>" in html
    assert "DIFFERENT" not in html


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
        if which == "nl" or np.isfinite(w.time_s):   # the witness says when theta attains its bound
            k = int(np.argmin(np.abs(tr.t - w.time_s)))
            assert abs(tr.t[k] - w.time_s) < 1e-9 and tr.theta[k] == tr.value, (tr.residual, tr.side)
        assert tr.identical


def test_report_command_rebuilds(nl_out, capsys):
    for name in ("report.html", "witness_theta.png", "convergence.png"):
        (nl_out / name).unlink()
    assert main(["report", str(nl_out)]) == 0
    assert (nl_out / "report.html").is_file() and (nl_out / "convergence.png").is_file()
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
                       capture_output=True, text=True, timeout=120)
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
