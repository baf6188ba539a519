"""wcopt migrate: version-1 campaigns (the files of commit 3625f03) become version-2 campaigns with the same families."""

import os
import subprocess
import sys

import pytest

from wcopt.errors import SpecError
from wcopt.migrate import migrate_campaign
from wcopt.model import load_model
from wcopt.scenarios import expand
from wcopt.spec import load_campaign

from tests.conftest import DATA, ROOT

V1 = DATA / "v1"


def _families(campaign_file):
    c = load_campaign(campaign_file)
    model = load_model(str((campaign_file.parent / c.model).resolve()))
    fams, subs, S = expand(c, model)
    return [(f.id, f.column, f.fixed, f.variables, f.onset, f.window_offset_s) for f in fams], len(subs), S.tolist()


@pytest.mark.parametrize("old,new", [("paper.yaml", "paper.yaml"), ("paper_linear.yaml", "paper_linear.yaml")])
def test_migrated_campaign_expands_as_the_rewritten_one(tmp_path, old, new):
    out = tmp_path / new
    res = subprocess.run([sys.executable, "-m", "wcopt.cli", "migrate", str(V1 / old), "--out", str(out)],
                         capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    got, want = _families(out), _families(ROOT / "campaigns" / new)
    if new == "paper_linear.yaml":    # v1's grid search becomes the default optimizer, said in a note
        assert "search (grid + local refinement)" in res.stderr and "parameters.ka in mm/s/mA" in res.stderr
    assert got == want


def test_refuses_what_it_cannot_say(tmp_path):
    two = tmp_path / "two.yaml"
    two.write_text((V1 / "paper.yaml").read_text().replace(
        "- {name: cruise, altitude_m: 3000, speed_mps: 90, dP_scale: {min: 0.9, max: 1.0}}",
        "- {name: cruise, altitude_m: 3000, speed_mps: 90, dP_scale: 0.8}").replace(
        "model: ../../../", f"model: {ROOT}/"))
    with pytest.raises(SpecError, match="dP_scale differs between cells"):
        migrate_campaign(two)
    with pytest.raises(SpecError, match="not a version-1 campaign"):
        migrate_campaign(ROOT / "campaigns" / "paper.yaml")


def test_old_file_error_points_to_migrate():
    with pytest.raises(SpecError, match="wcopt migrate FILE"):
        load_campaign(V1 / "paper.yaml")


@pytest.mark.parametrize("old,new,field", [("alpha: 0.2, beta", "alpha: -1.0, beta", "evaluation.alpha"),
                                           ("duration_s: 20.0", "duration_s: 0.0", "duration_s")])
def test_values_version_2_would_refuse_are_refused_at_migration(tmp_path, old, new, field):
    """A v1 file with a value that `wcopt run` would refuse after migration: one line now, nothing written."""
    from wcopt.cli import main
    bad = tmp_path / "bad.yaml"
    text = (V1 / "paper_linear.yaml").read_text()
    assert old in text
    bad.write_text(text.replace(old, new).replace("model: ../../../", f"model: {ROOT}/"))
    with pytest.raises(SpecError, match=rf"bad\.yaml: its version-2 form is invalid: {field}"):
        migrate_campaign(bad)
    assert main(["migrate", str(bad), "--out", str(tmp_path / "new.yaml")]) == 2
    assert not (tmp_path / "new.yaml").exists()


def _migrate_to(out, *flags) -> tuple[int, list[str]]:
    """Exit code and stderr lines of ``wcopt migrate paper_linear.yaml --out OUT`` in a child (no hang)."""
    p = subprocess.run([sys.executable, "-m", "wcopt.cli", "migrate", str(V1 / "paper_linear.yaml"), "--out",
                        str(out), *flags], capture_output=True, text=True, cwd=ROOT, timeout=120,
                       stdin=subprocess.DEVNULL)
    return p.returncode, p.stderr.strip().splitlines()


@pytest.mark.parametrize("kind", ["symbolic link", "terminal link", "hard link", "FIFO", "folder"])
def test_force_replaces_a_regular_file_only(tmp_path, kind):
    """`--out LINK --force` once replaced the link (with /dev/stdout, the system's link): a symbolic link,
    a hard link, a FIFO or a folder at --out is one line naming it, with or without --force, left as it is."""
    victim = tmp_path / "victim.yaml"
    victim.write_text("precious\n")
    out = tmp_path / "new.yaml"
    if kind == "symbolic link":
        out.symlink_to(victim)
    elif kind == "terminal link":            # what /dev/stdout is: a link to the process's descriptor 1
        out.symlink_to("/proc/self/fd/1")
    elif kind == "hard link":
        os.link(victim, out)
    elif kind == "FIFO":
        os.mkfifo(out)
    else:
        out.mkdir()
    before = os.lstat(out)
    for flags in ((), ("--force",)):
        code, lines = _migrate_to(out, *flags)
        shown = kind if kind != "terminal link" else "symbolic link"
        assert code == 2 and len(lines) == 1 and lines[0].startswith("wcopt: error:"), (flags, code, lines)
        assert f"{out} (--out): is a {shown}" in lines[0], lines
    after = os.lstat(out)
    assert (after.st_ino, after.st_mode) == (before.st_ino, before.st_mode) and victim.read_text() == "precious\n"
    if kind == "terminal link":
        assert os.readlink(out) == "/proc/self/fd/1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new.yaml", "victim.yaml"]     # no temporary left


def test_force_still_replaces_a_regular_file(tmp_path):
    out = tmp_path / "new.yaml"
    out.write_text("an older migration\n")
    assert _migrate_to(out)[0] == 2 and out.read_text() == "an older migration\n"    # exists: --force needed
    code, lines = _migrate_to(out, "--force")
    assert code == 0, lines
    assert load_campaign(out).name and os.stat(out).st_nlink == 1
