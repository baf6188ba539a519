"""Where the command line's text goes: ``--json`` on the command's standard output, errors as one line.

Shared by the commands (:mod:`wcopt.cli.commands`), the parser
(:mod:`wcopt.cli.parser`, a usage error) and the process guard
(:mod:`wcopt.cli.process`, every other error).
"""

from __future__ import annotations

import json
import re
import sys

__all__: list[str] = []     # the command line's own helpers

#: Where ``--json`` output goes: the standard output main() was called with (everything else that
#: prints meanwhile, a model's own text included, goes to stderr).
_JSON_OUT: list = []


def _emit_json(data) -> None:
    """Print ``data`` as strict JSON on the command's standard output."""
    from wcopt.files.export import strict_json
    print(json.dumps(strict_json(data), indent=1, allow_nan=False), file=_JSON_OUT[-1] if _JSON_OUT else sys.stdout)


#: What ``_error`` prints itself: a message that already begins so is not prefixed twice.
_WCOPT_PREFIX = re.compile(r"^(?:wcopt:\s*(?:error:\s*)?)+")


def _error(text: str) -> None:
    """Print ``text`` as one ``wcopt: error:`` line, control characters made visible."""
    from wcopt.files.untrusted import printable     # names and units from files never reach the terminal raw
    lines = [" ".join(x.split()) for x in text.splitlines() if x.strip()] or ["error"]
    line = lines[0] + (f" (and: {'; '.join(lines[1:])})" if len(lines) > 1 else "")
    line = _WCOPT_PREFIX.sub("", line) or "error"    # a message that already starts "wcopt: (error:)"
    print(f"wcopt: error: {printable(line)[:2000]}", file=sys.stderr)
