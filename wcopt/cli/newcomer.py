"""The commands for a newcomer's own model: ``wcopt describe MODEL`` and ``wcopt new NAME``.

``describe`` prints what a model declares (:mod:`wcopt.model.describe`);
``new`` writes a small, complete model and a campaign that runs as it is,
from the templates shipped in ``wcopt/templates/`` (package data). As in
:mod:`wcopt.cli.commands`, each ``_cmd_<name>(args)`` returns the exit code
and raises on bad input; the engine is imported inside the command.
"""

from __future__ import annotations

import keyword
from importlib import resources
from pathlib import Path

from wcopt.cli.output import _emit_json
from wcopt.errors import SpecError

__all__: list[str] = []     # the commands are reached through wcopt.cli.parser.build_parser

#: Templates of ``wcopt new``, by kind: (model file, campaign file) in ``wcopt/templates/``.
TEMPLATES = {"linear": ("linear.py.tmpl", "linear.yaml.tmpl"),
             "nonlinear": ("nonlinear.py.tmpl", "nonlinear.yaml.tmpl")}
#: What the templates write for the model's name.
_PLACEHOLDER = "{{NAME}}"


def _cmd_describe(args) -> int:
    from wcopt.model.describe import describe_model
    from wcopt.model.loader import load_model

    description = describe_model(load_model(args.model), source=args.model)
    if args.json:
        _emit_json(description.to_dict())
    else:
        print(description.to_text())
    return 0


def template_text(kind: str, which: int, name: str) -> str:
    """The text of a template (0: model, 1: campaign) with the model's name put in."""
    text = resources.files("wcopt").joinpath("templates").joinpath(TEMPLATES[kind][which]).read_text(encoding="utf-8")
    return text.replace(_PLACEHOLDER, name)


def _cmd_new(args) -> int:
    name = args.name
    if not name.isidentifier() or keyword.iskeyword(name) or not name.isascii():
        raise SpecError(f"wcopt new {name!r}: NAME must be a Python identifier (letters, digits, _; not starting "
                        f"with a digit), e.g. my_motor")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise SpecError(f"wcopt new: --out {out} exists and is not a folder")
    kind = "linear" if args.linear else "nonlinear"
    files = (out / f"{name}.py", out / f"{name}.yaml")
    existing = [str(p) for p in files if p.exists() or p.is_symlink()]
    if existing and not args.force:
        raise SpecError(f"wcopt new: {' and '.join(existing)} {'exists' if len(existing) == 1 else 'exist'} already "
                        f"(--force overwrites)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SpecError(f"wcopt new: cannot create --out {out}: {exc.strerror or exc}") from None
    from wcopt.files.outdir import write_text_atomic       # a link or a special file there is refused, not followed
    for which, path in enumerate(files):
        write_text_atomic(path, template_text(kind, which, name))
    print(f"wrote {files[0]} (a {kind} model) and {files[1]} (its campaign). Next:\n"
          f"  wcopt describe {files[0]}\n  wcopt run {files[1]}")
    return 0
