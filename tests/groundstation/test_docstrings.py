"""numpydoc on the ground station's public API, checked as python-control checks its own: every
public function and class of every public module of ``aeroctl`` has a docstring; a function
that takes arguments has a ``Parameters`` section naming each of them, one that returns a value
a ``Returns`` section."""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import re
import textwrap

import pytest


def _public_modules() -> list[str]:
    """Every module of the package whose name has no part starting with ``_``."""
    import aeroctl

    return sorted(
        m.name
        for m in pkgutil.walk_packages(aeroctl.__path__, "aeroctl.")
        if not any(part.startswith("_") for part in m.name.split("."))
    )


# the verb modules' register(sub) and run(args) are the command line's plumbing, documented once
# in aeroctl.verbs (their behaviour is each verb's --help)
VERB_ENTRY_POINTS = ("register", "run")
PUBLIC_API = _public_modules()
SECTION = re.compile(r"^(\w[\w ]*)\n-{3,}\n", re.M)


def _public(mod):
    names = getattr(mod, "__all__", None) or [n for n in vars(mod) if not n.startswith("_")]
    for name in names:
        if mod.__name__.startswith("aeroctl.verbs.") and name in VERB_ENTRY_POINTS:
            continue
        obj = getattr(mod, name)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            if obj.__module__ == mod.__name__ or name in getattr(mod, "__all__", ()):
                yield name, obj


def _sections(doc: str) -> dict[str, str]:
    """numpydoc section title -> its body."""
    marks = list(SECTION.finditer(doc))
    return {
        m.group(1): doc[m.end() : marks[i + 1].start() if i + 1 < len(marks) else len(doc)] for i, m in enumerate(marks)
    }


def _documented_names(body: str) -> set[str]:
    """Names on the unindented ``name : type`` (or ``a, b : type``) lines of a section."""
    out = set()
    for line in body.splitlines():
        if line and not line[0].isspace():
            out |= {n.strip().lstrip("*") for n in line.split(" : ")[0].split(",")}
    return out


def _returns_value(fn) -> bool:
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
    except (OSError, TypeError, SyntaxError):
        return False
    f = tree.body[0]
    if getattr(f, "returns", None) is not None:
        return not (isinstance(f.returns, ast.Constant) and f.returns.value is None)
    nested = {id(n) for n in ast.walk(f) if n is not f and isinstance(n, (ast.FunctionDef, ast.Lambda))}
    inner = {id(m) for n in ast.walk(f) if id(n) in nested for m in ast.walk(n)}
    return any(
        isinstance(n, ast.Return)
        and n.value is not None
        and id(n) not in inner
        and not (isinstance(n.value, ast.Constant) and n.value.value is None)
        for n in ast.walk(f)
    )


def _problems(modname: str) -> list[str]:
    mod = importlib.import_module(modname)
    out = []
    for name, obj in _public(mod):
        doc = inspect.getdoc(obj) or ""
        where = f"{modname}.{name}"
        if not doc.strip():
            out.append(f"{where}: no docstring")
            continue
        if inspect.isclass(obj):
            continue
        sec = _sections(doc)
        params = [p for p in inspect.signature(obj).parameters if p not in ("self", "cls")]
        if params:
            if "Parameters" not in sec:
                out.append(f"{where}: no Parameters section")
            else:
                missing = [p for p in params if p not in _documented_names(sec["Parameters"])]
                if missing:
                    out.append(f"{where}: Parameters does not name {missing}")
        if _returns_value(obj) and not ({"Returns", "Yields"} & sec.keys()):
            out.append(f"{where}: returns a value but has no Returns section")
    return out


@pytest.mark.parametrize("modname", PUBLIC_API)
def test_public_api_has_numpydoc(modname):
    problems = _problems(modname)
    assert not problems, "\n".join(problems)


def test_every_public_module_is_checked():
    assert {"aeroctl.design", "aeroctl.link.framing", "aeroctl.ops.client", "aeroctl.verbs.sim"} <= set(PUBLIC_API)
    assert not any(m.startswith("aeroctl._") or ".__" in m for m in PUBLIC_API)


def test_the_verb_entry_points_are_documented_once():
    import aeroctl.verbs

    doc = inspect.getdoc(aeroctl.verbs)
    assert all(f"``{name}(" in doc for name in VERB_ENTRY_POINTS)


def test_the_check_catches_a_missing_section():
    def f(x, y=1):
        """Sum.

        Parameters
        ----------
        x : int
            First.
        """
        return x + y

    sec = _sections(inspect.getdoc(f))
    assert _documented_names(sec["Parameters"]) == {"x"}
    assert _returns_value(f) and "Returns" not in sec
