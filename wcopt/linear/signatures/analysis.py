"""Phase 5: the analysis of a model (``wcopt signatures``) and its text."""

from __future__ import annotations

from dataclasses import dataclass

from wcopt.linear.filters import connect, internal_form
from wcopt.linear.lti import is_identically_zero
from wcopt.linear.signatures.achievable import AFSM, achievable_signatures
from wcopt.linear.signatures.algebra import TRANSIENT, _entry, _fmt, _json_row
from wcopt.linear.signatures.compare import ReferenceComparison, compare_with_reference
from wcopt.linear.signatures.designed import MAX_COMBINATIONS, DesignedSelection, select_designed
from wcopt.linear.signatures.isolation import IsolationProperties, isolation_properties
from wcopt.linear.signatures.structure import NUMERIC_RTOL, structure_matrix, structure_matrix_numeric

__all__ = ["SignatureReport", "analyze"]


@dataclass(frozen=True, slots=True)
class SignatureReport:
    """Fault-signature analysis of a model's plant and filter bank.

    Attributes
    ----------
    model : str
        Model name.
    faults, residuals : tuple of str
        Column and row names of the structure matrix.
    structure_matrix : tuple of tuple of int
        Exact structure of the model's bank, shape (n_residuals, n_faults).
    structure_matrix_numeric : tuple of tuple of int
        Same, from the numeric realization (:func:`structure_matrix_numeric`).
    u_decoupled : bool
        The bank's ``u -> r`` (and ``d -> r``) is identically zero.
    afsm : AFSM
        Achievable rows with certified generators.
    isolation : IsolationProperties
        Of the structure matrix.
    selection : DesignedSelection
        Smallest unidirectional strong isolating set of AFSM rows.
    comparisons : tuple of ReferenceComparison
        The bank's rows vs the AFSM, then each of the model's references.
    model_designed : tuple of tuple of int
        The model's declared S-bar.
    matches_designed : bool
        ``structure_matrix == model_designed``.
    tolerances : dict
        Tolerances used, by name.
    """

    model: str
    faults: tuple[str, ...]
    residuals: tuple[str, ...]
    structure_matrix: tuple[tuple[int, ...], ...]
    structure_matrix_numeric: tuple[tuple[int, ...], ...]
    u_decoupled: bool
    afsm: AFSM
    isolation: IsolationProperties
    selection: DesignedSelection
    comparisons: tuple[ReferenceComparison, ...]
    model_designed: tuple[tuple[int, ...], ...]
    matches_designed: bool
    tolerances: dict

    def to_dict(self) -> dict:
        """One JSON-safe object with keys ``faults``, ``residuals``, ``legend``,
        ``structure_matrix``, ``afsm``, ``isolation``, ``designed``, ...

        Every signature row (structure matrices, AFSM rows, designed
        selection, comparisons) has entries 1, 0 and ``"t"`` (transient
        only), as ``legend`` says; ``model_designed`` is the model's S-bar,
        with -1 for "don't care".
        """
        return {
            "model": self.model,
            "faults": list(self.faults),
            "residuals": list(self.residuals),
            "legend": dict(LEGEND),
            "structure_matrix": [_json_row(r) for r in self.structure_matrix],
            "structure_matrix_numeric": [_json_row(r) for r in self.structure_matrix_numeric],
            "numeric_agrees": self.structure_matrix == self.structure_matrix_numeric,
            "u_decoupled": self.u_decoupled,
            "model_designed": [list(r) for r in self.model_designed],
            "matches_model_designed": self.matches_designed,
            "afsm": self.afsm.to_dict(),
            "afsm_pole_per_s": self.afsm.pole,
            "afsm_uncertified": [_json_row(r) for r in self.afsm.uncertified],
            "isolation": self.isolation.to_dict(),
            "designed": [_json_row(r) for r in self.selection.rows],
            "designed_selection": self.selection.to_dict(),
            "comparison": {c.label: c.to_dict() for c in self.comparisons},
            "tolerances": dict(self.tolerances),
        }

    def format_text(self) -> str:
        """Human-readable multi-line report."""
        out = [f"Fault signatures of model {self.model!r}", ""] + self._structure_lines()
        out += [""] + _afsm_lines(self.afsm, self._width()) + [""] + self._selection_lines()
        for c in self.comparisons:
            out += ["", *_comparison_lines(c)]
        return "\n".join(out)

    def _width(self) -> int:
        return max(4, *(len(x) for x in self.faults))

    def _table(self, rows, names) -> list[str]:
        """Rows of ternary entries under the fault names, one line per named row."""
        w = self._width()
        nw = max([3] + [len(n) for n in names])
        head = " " * (nw + 2) + " ".join(x.rjust(w) for x in self.faults)
        return [head] + [f"{n:<{nw}}  " + " ".join(str(_entry(v)).rjust(w) for v in r) for n, r in zip(names, rows)]

    def _structure_lines(self) -> list[str]:
        """The bank's structure matrix, its checks, and its isolation."""
        f, yes = self.faults, _YES
        out = [f"Structure matrix of the filter bank (exact; 1 steady, {TRANSIENT} transient only, 0 decoupled; as "
               f"an S-bar entry, {TRANSIENT} is -1, \"don't care\"):"]
        out += ["  " + line for line in self._table(self.structure_matrix, self.residuals)]
        out.append(f"  numeric structure (rtol {self.tolerances['numeric_rtol']:g}) agrees: "
                   f"{yes[self.structure_matrix == self.structure_matrix_numeric]}")
        out.append(f"  u -> r identically zero: {yes[self.u_decoupled]}")
        out.append(f"  equals the model's designed S-bar: {yes[self.matches_designed]}")
        for r, d, name in zip(self.structure_matrix, self.model_designed, self.residuals):
            if tuple(r) != tuple(d):
                out.append(f"    {name}: computed {_fmt(r)}, designed S-bar {_fmt(d, sbar=True)}")
        iso = self.isolation
        out += ["", "Isolation of the structure matrix: "
                f"strong {yes[iso.strong]}, unidirectional strong {yes[iso.unidirectional_strong]}, "
                f"weak {yes[iso.weak]}"]
        if iso.missing_pairs:
            out.append("  unseparated ordered pairs: " + ", ".join(f"({f[i]}, {f[k]})" for i, k in iso.missing_pairs))
        return out

    def _selection_lines(self) -> list[str]:
        """The designed selection: its rows, generators and bank, or why there is none."""
        sel = self.selection
        if not sel.found:
            return ["Designed selection: no set of achievable rows is unidirectional strong isolating"
                    + ("" if sel.search_complete else " (search cap reached)")]
        out = [f"Designed selection: {len(sel.rows)} rows, unidirectional strong isolating"
               f"{'' if sel.search_complete else ' (search cap reached: may not be smallest)'}:"]
        out += ["  " + line for line in self._table(sel.rows, sel.bank.residuals)]
        out += [f"  {n}: {g}" for n, g in zip(sel.bank.residuals, sel.generator_strings)]
        out.append(f"  bank: minimal realization, {sel.bank.ss.n_states} states")
        return out


_YES = {True: "yes", False: "no"}

#: The entries of every signature row in ``wcopt signatures``' output (text and JSON); ``model_designed``
#: is an S-bar, whose -1 is "don't care".
LEGEND = (("1", "steady-state response: R(0) != 0 (or a pole at 0)"),
          (TRANSIENT, "transient only: R(0) = 0 but R is not 0; as an S-bar entry it is -1, \"don't care\""),
          ("0", "decoupled: R is identically 0"))


def _afsm_lines(a: AFSM, w: int) -> list[str]:
    """The AFSM rows (strongest marked ``*``), their zero sets and generators; ``w``: column width."""
    out = [f"AFSM: {len(a.rows)} certified rows ({sum(a.strongest)} strongest, marked *), "
           f"generator poles at -{a.pole:g} 1/s, exact arithmetic ({TRANSIENT}: transient only):"]
    out.append("   " + " ".join(x.rjust(w) for x in a.faults) + "   decoupled")
    for r, st, z, g in zip(a.rows, a.strongest, a.decoupled, a.generator_strings):
        out.append(("*  " if st else "   ") + " ".join(str(_entry(v)).rjust(w) for v in r)
                   + f"   {{{', '.join(z)}}}   {g}")
    if a.uncertified:
        out.append("  NOT listed (generator failed certification): " + ", ".join(map(_fmt, a.uncertified)))
    return out


def _comparison_lines(c: ReferenceComparison) -> list[str]:
    """One reference compared with the AFSM, row by row."""
    out = [f"Comparison of {c.label} with the AFSM:"]
    for k, e in enumerate(c.entries, 1):
        out.append(f"  row {k:2d} {_fmt(e.row)}: {e.status}" + ("" if e.status == "strongest" else f": {e.reason}"))
    bad = [k for k, e in enumerate(c.entries, 1) if e.status != "strongest"]
    if bad:
        out.append(f"  {c.label} is not the strongest at row(s) {', '.join(map(str, bad))}")
    for r in c.missing_strongest:
        out.append(f"  {c.label} misses the achievable strongest row {_fmt(r)}")
    return out


def analyze(model, pole: float = 1.0) -> SignatureReport:
    """Structure, AFSM, isolation and designed selection of a linear model.

    Parameters
    ----------
    model : wcopt.model.LinearModel
        Used at its nominal parameters.
    pole : float
        Pole [1/s] (> 0) of the AFSM generators' stable factors.

    Returns
    -------
    SignatureReport
        Exact analysis; only :attr:`SignatureReport.structure_matrix_numeric`
        uses a tolerance (``rtol = 1e-9``, see :func:`structure_matrix_numeric`).
        The model's ``references`` (e.g. a paper's printed matrices) are
        compared with the AFSM too.
    """
    plant, bank = model.plant(), model.filter_bank()
    form = internal_form(plant, bank)
    S = structure_matrix(form)
    y_cols, u_cols = bank.check_against(plant)
    q = bank.n_residuals
    full = connect(plant.ss, bank.ss, y_cols, u_cols, plant.indices("u"))
    Sn = structure_matrix_numeric(full.select(outputs=range(q), inputs=plant.indices("f")))
    u_dec = all(is_identically_zero(e) for g in ("u", "d") for e in form.R[g])
    afsm = achievable_signatures(plant, pole)
    faults = afsm.faults
    comps = [compare_with_reference(afsm, S, "filter bank")]
    comps += [compare_with_reference(afsm, rows, label) for label, rows in dict(model.references).items()]
    designed = tuple(tuple(int(v) for v in r) for r in model.designed)
    as_tuple = tuple(tuple(int(v) for v in r) for r in S)
    return SignatureReport(
        model.name, faults, bank.residuals, as_tuple, tuple(tuple(int(v) for v in r) for r in Sn),
        bool(u_dec), afsm, isolation_properties(S, faults), select_designed(afsm), tuple(comps),
        designed, as_tuple == designed,
        {"exact": "structure, AFSM, certification: exact rational arithmetic, no tolerance",
         "numeric_rtol": NUMERIC_RTOL, "max_combinations": MAX_COMBINATIONS},
    )
