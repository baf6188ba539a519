
import json
import sys

import matplotlib
import pytest
import yaml
from matplotlib.figure import Figure

import wcopt
from wcopt.contract import parameter_matrix
from wcopt.errors import SpecError
from wcopt.export import format_report, margins_figure, plot_margins, read_thresholds, write_thresholds
from wcopt.report import convergence_figure, plot_convergence, plot_witness_theta, witness_theta_figure
from wcopt.thresholds import ThresholdSet

from tests.conftest import DATA
from tests.test_thresholds import small_threshold_set


@pytest.fixture(scope="module")
def exported(tmp_path_factory, paper_adapter):
    ts = wcopt.run(DATA / "tiny.yaml")
    path = write_thresholds(ts, tmp_path_factory.mktemp("out") / "thresholds.yaml")
    return ts, path


def same_content(a, b) -> bool:
    """Equal ThresholdSet contents, NaN equal to NaN (strict JSON spells it the same)."""
    return json.dumps(a.to_dict(), sort_keys=True) == json.dumps(b.to_dict(), sort_keys=True)


def test_roundtrip(exported):
    ts, path = exported
    back = read_thresholds(path)
    assert [r.residual for r in back.residuals] == [r.residual for r in ts.residuals]
    assert same_content(back, ts)
    doc = yaml.safe_load(path.read_text())
    assert doc["schema_version"] == 2 and doc["kind"] == "wcopt-thresholds"
    assert len(doc["provenance"]["campaign"]["sha256"]) == 64
    assert doc["wcopt_version"]


def test_witnesses_replay_bit_for_bit(exported, paper_adapter):
    ts, path = exported
    back = read_thresholds(path)
    h = back.provenance["horizon"]
    assert h["sample_time_s"] == paper_adapter.frame_s
    sim = paper_adapter.simulator()
    n = 0
    for j, res in enumerate(back.residuals):
        for w, kind in ((res.witness_false, "sup"), (res.witness_detect, "window")):
            if w is None:
                continue
            sc = w.scenario                   # as read back from thresholds.yaml
            assert sc.duration_s == h["duration_s"]
            out = sim.run(parameter_matrix(paper_adapter, [dict(sc.parameters)]), [sc.seed], sc.duration_s,
                          window_s=[sc.window_s], traces=True)
            theta = out.theta[0, j]
            k = int(round(w.time_s / h["sample_time_s"]))
            assert theta[k] == w.value          # exact, not approximate
            if kind == "sup":
                assert theta.max() == w.value
            else:
                assert out.window_min[0, j] == w.value
            n += 1
    assert n == 13


def test_bad_thresholds_files(tmp_path):
    p = tmp_path / "x.yaml"
    p.write_text("a: 1\n")
    with pytest.raises(SpecError, match="not a wcopt thresholds file"):
        read_thresholds(p)
    p.write_text("kind: wcopt-thresholds\nschema_version: 99\n")
    with pytest.raises(SpecError, match="schema_version 99"):
        read_thresholds(p)


def test_report_and_plot(exported, tmp_path):
    ts, _ = exported
    text = format_report(ts)
    for r in ts.residuals:
        assert f"| {r.residual} |" in text
    assert "reference thresholds" in text
    png = plot_margins(ts, tmp_path / "m.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_file_is_the_dict_of_the_set(exported):
    ts, path = exported
    assert yaml.safe_load(path.read_text()) == yaml.safe_load(yaml.safe_dump(ts.to_dict(), sort_keys=False))
    assert ThresholdSet.from_dict(ts.to_dict()) == ts
    assert same_content(ThresholdSet.from_dict(ts.to_dict()), read_thresholds(path))
    with pytest.raises(SpecError, match="here: not a wcopt thresholds file"):
        ThresholdSet.from_dict([], "here")


def test_read_back_equals_written(exported):
    ts, path = exported
    back = read_thresholds(path)
    assert back.residuals == ts.residuals
    assert ThresholdSet.from_dict(ts.to_dict()) == read_thresholds(path)


@pytest.fixture
def svg_backend(monkeypatch):
    """The backend set to svg (as a user might have set another), restored after; matplotlib.use refused."""
    before = matplotlib.get_backend()
    matplotlib.use("svg")

    def refuse(*args, **kwargs):
        raise AssertionError(f"the figure code called matplotlib.use{args}")

    monkeypatch.setattr(matplotlib, "use", refuse)
    n_pyplot = len(sys.modules["matplotlib.pyplot"].get_fignums()) if "matplotlib.pyplot" in sys.modules else 0
    yield
    monkeypatch.undo()
    if "matplotlib.pyplot" in sys.modules:   # no figure left open in pyplot's registry
        assert len(sys.modules["matplotlib.pyplot"].get_fignums()) == n_pyplot
    matplotlib.use(before)


def test_margins_figure_leaves_the_backend_alone(svg_backend, tmp_path):
    ts = small_threshold_set()
    fig = margins_figure(ts)
    assert isinstance(fig, Figure)
    (ax,) = fig.axes
    assert ax.get_title() == "Bounds and thresholds per residual" and ax.get_yscale() == "log"
    assert len(ax.patches) == 2 * len(ts.residuals)
    assert [t.get_text() for t in ax.get_xticklabels()] == ["r1\n[mm]", "<r&1>\n[deg<&>]", "r3\n[mm/s]"]
    png = plot_margins(ts, tmp_path / "m.png")
    assert png == tmp_path / "m.png" and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert matplotlib.get_backend() == "svg"


def test_report_figures_leave_the_backend_alone(svg_backend, tmp_path):
    ts = small_threshold_set()
    fig = witness_theta_figure(ts, [])
    assert isinstance(fig, Figure) and len(fig.axes) == len(ts.residuals)
    subproblems = [{"id": "a/r1:false", "residual": "r1", "side": "false", "value": 0.2, "runs": [
                        {"seed": 0, "method": "direct-l", "history": [[1, -0.1], [10, -0.2]]},
                        {"seed": 1, "method": "crs2", "history": [[1, -0.15], [10, -0.19]]}]},
                   {"id": "b/r1:false", "residual": "r1", "side": "false", "value": 0.1,
                    "history": [[1, -0.1]], "seed": 0, "method": "grid"},   # a file without runs
                   {"id": "c/r3:detect", "residual": "r3", "side": "detect", "value": 1.0,
                    "history": [[1, 2.0], [5, 1.0]], "seed": 0, "method": "direct-l"}]
    fig = convergence_figure(subproblems, ["r1", "<r&1>", "r3"])
    assert isinstance(fig, Figure)
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in panels] == ["r1", "<r&1>", "r3"]     # one panel per residual
    # r1: both restarts of the defining subproblem and the best restart of the next one
    lines = panels[0].lines
    assert [ln.get_label() for ln in lines][::2] == ["J^f 1 (2 runs)", "J^f 2 (1 runs)"] and len(lines) == 3
    assert lines[0].get_color() == lines[1].get_color() != lines[2].get_color()    # a colour per subproblem
    assert not panels[1].lines and [ln.get_linestyle() for ln in panels[2].lines] == ["--"]
    for plot, args in ((plot_witness_theta, (ts, [])), (plot_convergence, (subproblems, ["r1"]))):
        png = plot(*args, tmp_path / f"{plot.__name__}.png")
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert matplotlib.get_backend() == "svg"


def test_a_full_disk_leaves_the_previous_file_whole(tmp_path, monkeypatch):
    import errno
    import os

    from wcopt.export import write_text_atomic
    path = tmp_path / "thresholds.yaml"
    path.write_text("the previous run's file\n")

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(SpecError, match=r"thresholds.yaml: cannot write: No space left on device \(the previous"):
        write_text_atomic(path, "a new file that never lands\n" * 1000)
    assert path.read_text() == "the previous run's file\n"
    assert [p.name for p in tmp_path.iterdir()] == ["thresholds.yaml"]      # no temporary file left


@pytest.mark.parametrize("kind", ["symbolic link", "hard link", "FIFO", "folder"])
def test_an_atomic_write_never_replaces_nor_writes_through_a_link(tmp_path, kind):
    """Renaming over a link would write through nothing, but it would replace a user's link (or
    /dev/stdout) silently: what is at the path must be a regular file with one link, else one line."""
    import os

    from wcopt.export import write_text_atomic
    victim = tmp_path / "victim"
    victim.write_text("precious\n")
    path = tmp_path / "thresholds.yaml"
    {"symbolic link": lambda: path.symlink_to(victim), "hard link": lambda: os.link(victim, path),
     "FIFO": lambda: os.mkfifo(path), "folder": path.mkdir}[kind]()
    before = os.lstat(path)
    with pytest.raises(SpecError, match=rf"thresholds\.yaml: is a {kind}"):
        write_text_atomic(path, "new\n")
    after = os.lstat(path)
    assert (after.st_ino, after.st_mode, after.st_nlink) == (before.st_ino, before.st_mode, before.st_nlink)
    assert victim.read_text() == "precious\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thresholds.yaml", "victim"]     # no temporary left
    write_text_atomic(tmp_path / "fresh.yaml", "new\n")                                       # a new file: written
    assert (tmp_path / "fresh.yaml").read_text() == "new\n"


def test_margins_figure_of_bounds_all_unbounded_draws_on_a_linear_axis(tmp_path):
    """on_divergence: worst over a box that diverges everywhere: J^f = J^d = inf, no threshold (was a ValueError)."""
    import math
    from wcopt.model.contract import Scenario
    from wcopt.thresholds import Witness, synthesize_thresholds
    sc = Scenario((), 1, 2.0, (1.1, 1.6))
    ts = synthesize_thresholds(["r1", "r2"], ["mm", "mm"], [Witness("a", sc, math.inf, 1.0)] * 2,
                               [None, Witness("b", sc, math.inf, 1.0)], ["f"], [[0], [1]])
    assert not any(math.isfinite(r.threshold) for r in ts.residuals)
    assert margins_figure(ts).axes[0].get_yscale() == "linear"
    assert plot_margins(ts, tmp_path / "m.png").read_bytes()[:4] == b"\x89PNG"
