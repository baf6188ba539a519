"""Wall time of the L1 proof (wcopt.linear.l1bound.prove_bracket) against the horizon, FFT against direct.

Side by side in one process, on the same campaign and the same boxes (the bisection visits the same
sub-boxes either way: the benchmark prints and checks their counts):

1. ``campaigns/paper_linear.yaml`` scaled to 30 s with frames of 10, 3 and 1 ms (3,001 / 10,001 / 30,001
   frames; a copy of the model with its ``sample_time_s`` changed and of the campaign, in a temporary
   folder), proved with the FFT window minima (the default) and with ``convolution="direct"``
   (numpy.convolve, O(N^2) per sub-box, the method the proof used before);
2. optionally the proof as it was before issue 21 (``--old REV``: wcopt/linear/l1bound.py at that git
   revision, loaded as a module) on the horizons up to ``--old-max-frames``;
3. ``wcopt run campaigns/paper_linear.yaml`` in a subprocess with a fresh cache: once with
   ``--no-proof``, once with the proof, total wall time each.

Usage: ``python benchmarks/proof.py [--frames 3001 10001 30001] [--no-direct-above 30001] [--old 4940511]
[--old-max-frames 3001] [--no-run]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import wcopt  # noqa: E402
from wcopt.linear.l1bound import prove_bracket  # noqa: E402
from wcopt.scenarios import expand  # noqa: E402
from machine import cpu_name  # noqa: E402  (benchmarks/machine.py)

DURATION_S = 30.0


def machine() -> str:
    cpu = cpu_name()
    load = " ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    return (f"{platform.platform()}, Python {platform.python_version()}, CPU {cpu}, {os.cpu_count()} cores, "
            f"load average {load}")


def scaled(tmp: Path, frames: int) -> Path:
    """paper_linear at ``frames`` frames over 30 s: a model copy with the frame changed, and its campaign."""
    dt = DURATION_S / (frames - 1)
    folder = tmp / f"n{frames}"
    folder.mkdir()
    text = (ROOT / "models" / "paper_linear.py").read_text()
    assert "sample_time_s=0.01," in text
    (folder / "paper_linear.py").write_text(text.replace("sample_time_s=0.01,", f"sample_time_s={dt!r},"))
    data = yaml.safe_load((ROOT / "campaigns" / "paper_linear.yaml").read_text())
    data.update(model="paper_linear.py", duration_s=DURATION_S)
    path = folder / "campaign.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def prove(path: Path, prover=prove_bracket, **options):
    campaign = wcopt.load_campaign(path)
    model = wcopt.load_model(str(path.parent / "paper_linear.py"))
    families, _, S = expand(campaign, model)
    t = time.perf_counter()
    bounds = prover(model, campaign, families, S, p=campaign.noise.coverage.beta, **options)
    return time.perf_counter() - t, bounds


def old_prover(rev: str):
    """prove_bracket of wcopt/linear/l1bound.py at git revision ``rev``, or None."""
    try:
        text = subprocess.run(["git", "show", f"{rev}:wcopt/linear/l1bound.py"], cwd=ROOT, check=True,
                              capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    path = Path(tempfile.mkdtemp()) / "l1bound_old.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("l1bound_old", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["l1bound_old"] = mod        # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod.prove_bracket


def summary(bounds) -> str:
    return " ".join(f"{b.residual} {b.j_false_upper:.6g}/{'-' if b.j_detect_lower is None else f'{b.j_detect_lower:.6g}'}"
                    for b in bounds)


def run_wall(cache: Path, out: Path, *flags) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "wcopt.cli", "run", str(ROOT / "campaigns" / "paper_linear.yaml"),
                    "--out", str(out), "--quiet", "--no-report", *flags], check=True, cwd=ROOT,
                   stdout=subprocess.DEVNULL, env=dict(os.environ, WCOPT_CACHE=str(cache), PYTHONPATH=str(ROOT)))
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[3001, 10001, 30001])
    ap.add_argument("--no-direct-above", type=int, default=30001, help="skip the direct method above these frames")
    ap.add_argument("--old", default=None, metavar="REV", help="also the proof at this git revision")
    ap.add_argument("--old-max-frames", type=int, default=3001)
    ap.add_argument("--no-run", action="store_true", help="skip the `wcopt run` timings")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    old = old_prover(args.old) if args.old else None
    if args.old and old is None:
        print(f"(no wcopt/linear/l1bound.py at {args.old}: the old proof is skipped)")
    print(f"{'frames':>7} {'fft s':>8} {'direct s':>9} {'ratio':>7} {'old s':>8} {'boxes':>7}  bracket (fft)")
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.frames:
            path = scaled(Path(tmp), n)
            t_fft, b_fft = prove(path)
            boxes = sum(b.n_boxes for b in b_fft)
            t_dir, ratio = float("nan"), float("nan")
            if n <= args.no_direct_above:
                t_dir, b_dir = prove(path, convolution="direct")
                assert sum(b.n_boxes for b in b_dir) == boxes, "the two methods visited other sub-boxes"
                ratio = t_dir / t_fft
            t_old = prove(path, old)[0] if old and n <= args.old_max_frames else float("nan")
            print(f"{n:7d} {t_fft:8.2f} {t_dir:9.2f} {ratio:7.1f} {t_old:8.2f} {boxes:7d}  {summary(b_fft)}",
                  flush=True)
        if not args.no_run:
            cache = Path(tmp) / "cache"
            cache.mkdir(mode=0o700)
            warm = run_wall(cache, Path(tmp) / "warm", "--no-proof")       # the first compile and caches
            skip = run_wall(cache, Path(tmp) / "skip", "--no-proof")
            full = run_wall(cache, Path(tmp) / "full")
            print(f"wcopt run campaigns/paper_linear.yaml: {full:.1f} s with the proof, {skip:.1f} s with --no-proof "
                  f"(first run, with compiles: {warm:.1f} s)")


if __name__ == "__main__":
    main()
