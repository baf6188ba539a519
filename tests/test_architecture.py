"""The package's shape (issue 19): layers as subpackages, no import cycle, the stage table complete, old paths kept."""

import ast
import importlib
import pkgutil
import subprocess
import sys

import pytest

import wcopt
from tests.conftest import ROOT

PKG = ROOT / "wcopt"


def _modules() -> dict:
    """Dotted name -> path of every module of the package (a package's ``__init__`` under the package's name)."""
    out = {}
    for path in PKG.rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _targets(node, here: str, is_package: bool, known: dict) -> set:
    """Modules of the package that one import statement loads (a ``from m import sub`` counts sub)."""
    if isinstance(node, ast.Import):
        return {a.name for a in node.names if a.name in known}
    base = here if is_package else here.rpartition(".")[0]
    if node.level:
        base = ".".join(base.split(".")[: len(base.split(".")) - node.level + 1])
        mod = f"{base}.{node.module}" if node.module else base
    else:
        mod = node.module or ""
    out = {mod} if mod in known else set()
    return out | {f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in known}


def _lazy_targets(tree, known: dict) -> set:
    """Modules named in string constants (lazy export tables, ``forwarder`` homes): imports on first use."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            for cand in (node.value, f"wcopt.{node.value}"):
                if cand in known and cand != "wcopt":
                    out.add(cand)
    return out


def import_graph() -> dict:
    """Module -> the package modules it imports: top level, function level and lazily by name."""
    known = _modules()
    graph = {}
    for name, path in known.items():
        tree = ast.parse(path.read_text())
        deps = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                deps |= _targets(node, name, path.name == "__init__.py", known)
        if path.name == "__init__.py":
            deps |= _lazy_targets(tree, known)
        graph[name] = deps - {name}
    return graph


def cycles(graph: dict) -> list:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter[0]; counter[0] += 1; stack.append(root); on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter[0]; counter[0] += 1; stack.append(w); on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop(); on.discard(w); comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_the_cycle_finder_finds_a_planted_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_not_even_through_a_function_level_import():
    assert cycles(import_graph()) == []


def test_no_module_of_wcopt_imports_an_old_flat_path():
    """The old paths (:data:`wcopt._package.MOVED`) are for users' files; wcopt's own code uses the new ones."""
    from wcopt._package import MOVED
    old = {f"wcopt.{k}" for k in MOVED}
    offenders = {}
    for name, path in _modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and not node.level and node.module:
                used = {node.module} | {f"{node.module}.{a.name}" for a in node.names}
            elif isinstance(node, ast.Import):
                used = {a.name for a in node.names}
            else:
                continue
            if used & old:
                offenders.setdefault(name, []).extend(sorted(used & old))
    assert offenders == {}


def test_engine_modules_import_no_package_init_that_forwards_names():
    """Inside wcopt, code imports from the module that owns a name, never through a package's forwarder."""
    forwarding = {"wcopt.model", "wcopt.report", "wcopt.cli"}
    graph = import_graph()
    offenders = {m: sorted(d & forwarding) for m, d in graph.items()
                 if d & forwarding and not m.startswith(tuple(f + "." for f in forwarding)) and m != "wcopt"}
    assert offenders == {}


def test_the_top_level_holds_at_most_16_modules():
    top = sorted(p.name for p in PKG.glob("*.py"))
    assert len(top) <= 16, top


def test_the_stage_table_names_every_module():
    doc = wcopt.__doc__
    missing = []
    for name in _modules():
        if name == "wcopt":
            continue
        short = name.removeprefix("wcopt.")
        leaf_ok = short in doc or f"wcopt.{short}" in doc
        if not leaf_ok:
            missing.append(short)
    assert missing == []


def test_every_module_imports_and_declares_what_it_exports():
    """Every file of the package imports, under its own name, and its ``__all__`` names only what it has."""
    imported, problems = set(), {}
    for info in pkgutil.walk_packages(wcopt.__path__, "wcopt."):
        if info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        imported.add(module.__name__)
        exported = getattr(module, "__all__", None)
        if exported is None:
            problems[info.name] = "no __all__"
        elif [n for n in exported if not hasattr(module, n)]:
            problems[info.name] = [n for n in exported if not hasattr(module, n)]
    assert problems == {}
    assert imported == set(_modules()) - {"wcopt", "wcopt.cli.__main__"}


@pytest.mark.parametrize("old, new", [("wcopt.plant", "wcopt.linear.plant"), ("wcopt.filters", "wcopt.linear.filters"),
                                      ("wcopt.lti", "wcopt.linear.lti"), ("wcopt.nonlinear", "wcopt.kernel.nonlinear"),
                                      ("wcopt.contract", "wcopt.model.contract"), ("wcopt.rng", "wcopt.kernel.rng"),
                                      ("wcopt.export", "wcopt.files.export"), ("wcopt.gate", "wcopt.checks.gate")])
def test_an_old_import_path_is_the_same_module_as_its_new_home(old, new):
    assert importlib.import_module(old) is importlib.import_module(new)


def test_the_names_of_the_old_model_module_are_served_by_the_package():
    from wcopt.model import LinearModel, fence, load_model, parse_model_ref  # noqa: F401  (old wcopt.model names)
    from wcopt.linear.model import LinearModel as New
    assert LinearModel is New
    with pytest.raises(ImportError, match="cannot import name 'nope'"):
        from wcopt.model import nope  # noqa: F401


def test_a_model_file_written_against_the_flat_package_loads(tmp_path):
    """A user's model file of before the layers (every import from the old flat modules) still loads."""
    model = tmp_path / "old_style.py"
    model.write_text((ROOT / "models" / "paper_linear.py").read_text())
    text = model.read_text()
    assert "from wcopt.plant import" in text and "from wcopt.filters import" in text    # the old paths
    code = (f"from wcopt.model import load_model\nm = load_model({str(model)!r})\n"
            "print(type(m).__name__, m.name)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("LinearAdapter")


def test_python_dash_m_wcopt_cli_still_runs():
    res = subprocess.run([sys.executable, "-m", "wcopt.cli", "--version"], capture_output=True, text=True)
    assert res.returncode == 0 and res.stdout.strip(), res.stderr


def test_an_api_function_named_like_an_old_module_stays_the_function():
    """``wcopt.validate`` and ``wcopt.detectability`` are functions, even once ``wcopt.validate`` is imported as a module."""
    code = ("import wcopt, wcopt.validate, wcopt.detectability\n"
            "from wcopt.validate import validate as v\n"
            "assert wcopt.validate is v and callable(wcopt.detectability), (wcopt.validate, wcopt.detectability)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


#: ``__all__`` of the six modules that users' model files import, as they were before the layers (73d0d48).
OLD_ALL = {
    'model': ('LinearModel', 'load_model', 'load_linear_model', 'import_model_file', 'model_bundle', 'bundle_sha', 'parse_model_ref', 'split_model_ref', 'fence', 'lingering_threads', 'model_exit_handlers'),
    'plant': ('INPUT_GROUPS', 'Plant'),
    'filters': ('FilterBank', 'InternalForm', 'first_order_form', 'first_order_form_symbolic', 'internal_form', 'connect'),
    'lti': ('s', 'StateSpace', 'rational', 'ss_to_tf', 'tf_to_ss', 'minimal_realization', 'dc_gain', 'markov_parameters', 'is_identically_zero'),
    'nonlinear': ('NonlinearModel', 'BatchSimulator', 'BatchOutput', 'Scenario', 'kernel_identity', 'ENGINES'),
    'contract': ('designed_problems', 'text_problems', 'Parameter', 'Kind', 'FaultInput', 'OperatingPoint', 'Declaration', 'Scenario', 'BatchOutput', 'CONTRACT_PARAMETERS', 'Batch', 'check_batch', 'check_diverged', 'window_frames', 'parameter_matrix', 'check_model'),
}


@pytest.mark.parametrize("module", sorted(OLD_ALL))
def test_every_public_name_of_an_old_model_module_still_imports_from_its_old_path(module):
    """A model file may import any name those modules exported: every one is there, by its old path."""
    old = importlib.import_module(f"wcopt.{module}")
    assert [n for n in OLD_ALL[module] if not hasattr(old, n)] == []


def test_python_dash_m_on_an_old_flat_path_runs_the_module(tmp_path):
    """``python -m wcopt.schemas DIR`` (the README's command before the layers) still writes the schemas."""
    res = subprocess.run([sys.executable, "-m", "wcopt.schemas", str(tmp_path)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["campaign.schema.json", "thresholds.schema.json"]
