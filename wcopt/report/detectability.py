"""The report's "Minimum detectable amplitudes" section and its figure (``wcopt detectability CAMPAIGN``).

``detectability.json`` (:class:`wcopt.tuning.amplitude.AmplitudeTable`) in a
run folder becomes a table (amplitude, bracket, witness per fault and
residual) and ``detectability.png`` (one panel per fault: the amplitude per
residual, its bracket, the campaign amplitude marked).
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path

from wcopt.errors import SpecError
from wcopt.tuning.amplitude import AmplitudeTable

__all__ = ["amplitudes_figure", "plot_amplitudes", "read_amplitudes", "detectability_html"]


def amplitudes_figure(table: AmplitudeTable):
    """One panel per fault family: the minimum detectable amplitude per residual.

    Parameters
    ----------
    table : AmplitudeTable
        The minimum amplitudes.

    Returns
    -------
    matplotlib.figure.Figure
        Bars of the amplitude (its bracket as an error bar; hatched up to the
        largest amplitude tried where it is not detected), a dashed line at
        the campaign amplitude.
    """
    from matplotlib.figure import Figure

    groups: dict = {}
    for e in table.entries:
        groups.setdefault((e.family_index, e.fault, e.kind, e.unit), []).append(e)
    n = max(1, len(groups))
    fig = Figure(figsize=(min(3.2 * n, 14), 3.6))
    axes = fig.subplots(1, n, squeeze=False)[0]
    for ax, ((_, fault, kind, unit), entries) in zip(axes, groups.items()):
        _panel(ax, entries)
        ax.set_title(f"{fault} {kind}", fontsize=9)
        ax.set_ylabel(f"amplitude [{unit}]", fontsize=8)
    fig.suptitle("Minimum detectable amplitude (J^d >= J_th over the campaign)", fontsize=10)
    fig.tight_layout()
    return fig


def _panel(ax, entries) -> None:
    """Bars of one fault's entries."""
    x = list(range(len(entries)))
    for i, e in enumerate(entries):
        if math.isfinite(e.amplitude):
            err = [[max(0.0, e.amplitude - e.bracket_lo)], [max(0.0, e.bracket_hi - e.amplitude)]]
            ax.bar(i, e.amplitude, 0.6, color="tab:green" if e.monotone else "tab:orange",
                   yerr=err if math.isfinite(e.bracket_lo) else None, capsize=3)
        elif math.isfinite(e.bracket_lo):
            ax.bar(i, e.bracket_lo, 0.6, color="white", edgecolor="tab:red", hatch="//")
            ax.annotate("not\ndetected", (i, e.bracket_lo), ha="center", va="bottom", fontsize=7, color="tab:red")
    campaign = next((e.campaign_amplitude for e in entries if math.isfinite(e.campaign_amplitude)), math.nan)
    if math.isfinite(campaign):
        ax.axhline(campaign, color="tab:blue", ls="--", lw=1, label="campaign")
        ax.legend(fontsize=7)
    ax.set_xticks(x, [e.residual for e in entries], fontsize=8)


def plot_amplitudes(table: AmplitudeTable, path) -> Path:
    """Write :func:`amplitudes_figure` as PNG.

    Parameters
    ----------
    table : AmplitudeTable
        The minimum amplitudes.
    path : path
        The PNG to write.

    Returns
    -------
    Path
        ``path``.
    """
    from wcopt.files.export import save_figure
    return save_figure(amplitudes_figure(table), path)


def read_amplitudes(path) -> AmplitudeTable:
    """Read a ``detectability.json``.

    Parameters
    ----------
    path : path
        The file (untrusted: read within size and depth limits).

    Returns
    -------
    AmplitudeTable

    Raises
    ------
    SpecError
        Unreadable, not JSON, or not a detectability file, in one line naming it.
    """
    from wcopt.files.untrusted import load_json
    try:
        return AmplitudeTable.from_dict(load_json(path, "detectability.json"))
    except SpecError as exc:
        text = str(exc)
        raise SpecError(text if text.startswith(str(path)) else f"{path}: {text}") from None


def _e(x) -> str:
    from wcopt.files.untrusted import printable
    return html.escape(printable(x), quote=True)


def _g(x: float) -> str:
    if math.isnan(x):
        return "–"
    return ("∞" if x > 0 else "−∞") if math.isinf(x) else f"{x:.5g}"


def _row(e) -> str:
    cls = "ok" if e.detected_at_campaign_amplitude else "bad"
    w = e.witness.description if e.witness else ""
    cells = [_e(e.fault), _e(e.kind), _e(e.residual), _g(e.amplitude), f"[{_g(e.bracket_lo)}, {_g(e.bracket_hi)}]",
             _e(e.unit), _g(e.campaign_amplitude), f'<span class="{cls}">{"yes" if e.detected_at_campaign_amplitude else "no"}</span>',
             "yes" if e.monotone else '<span class="bad">no</span>', str(e.evaluations), _e(e.note), _e(w)]
    left = {0, 1, 2, 5, 10, 11}
    return "<tr>" + "".join(f'<td class="l">{c}</td>' if i in left else f"<td>{c}</td>"
                            for i, c in enumerate(cells)) + "</tr>"


def detectability_html(out: Path, notes: list) -> list[str]:
    """The section of ``out/detectability.json``, if there is one (its figure written next to it).

    Parameters
    ----------
    out : Path
        The run folder.
    notes : list of str
        The report's notes; a file that does not read adds one.

    Returns
    -------
    list of str
        HTML parts (none when there is no ``detectability.json``).
    """
    path = Path(out) / "detectability.json"
    if not path.is_file():
        return []
    head = "<h2>Minimum detectable amplitudes (<code>wcopt detectability</code>)</h2>"
    try:
        table = read_amplitudes(path)
    except SpecError as exc:
        notes.append(f"detectability.json unreadable: {exc}")
        return [head, f'<p class="bad">detectability.json unreadable: {_e(exc)}</p>']
    names = ["fault", "kind", "residual", "amplitude", "bracket [lo, hi]", "unit", "campaign", "detected there",
             "monotone", "evaluations", "note", "witness at lo (not detected)"]
    header = "".join(f"<th>{_e(n)}</th>" for n in names)
    rows = "".join(_row(e) for e in table.entries)
    png = plot_amplitudes(table, Path(out) / "detectability.png")
    data = base64.b64encode(png.read_bytes()).decode("ascii")
    return [head,
            f"<p>Per fault and residual that must detect it: the smallest amplitude a with J^d(a) ≥ J_th over the "
            f"campaign's scenarios of that fault (bisection of worst-case searches, relative width "
            f"{table.rtol:g}). At <i>lo</i> a concrete scenario stays below J_th (a proof); at <i>hi</i> the "
            f"search's J^d reaches J_th (an estimate). Thresholds: <code>{_e(table.thresholds)}</code>; "
            f"{table.simulations} simulations, {table.wall_time_s:.1f} s.</p>",
            f"<table><thead><tr>{header}</tr></thead><tbody>{rows}</tbody></table>",
            f'<p><img src="data:image/png;base64,{data}" alt="minimum detectable amplitude per fault and '
            f'residual"></p><p class="note">Also written as <code>detectability.png</code> next to this file.</p>']
