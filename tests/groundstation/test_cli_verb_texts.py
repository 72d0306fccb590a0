"""A verb's --help texts come from its module docstring (cliutil.add_verb): the first line is
the verb's line in ``aeroctl --help``, the rest its description."""

from __future__ import annotations

import argparse
import importlib

import pytest

from aeroctl.cli import all_verbs, build_parser
from aeroctl.cliutil import add_verb


def _sub():
    return argparse.ArgumentParser(prog="aeroctl").add_subparsers()


def test_add_verb_takes_name_help_and_description_from_the_docstring():
    doc = """``aeroctl frob --hard``: frob the rig (signed)

    Frob it {times} times,
    then stop.
    """
    p = add_verb(_sub(), doc, times=3)
    assert p.prog == "aeroctl frob"
    assert p.description == "Frob it 3 times, then stop."
    sub = _sub()
    add_verb(sub, doc.replace("{times}", "two"))
    assert sub.choices["frob"].description == "Frob it two times, then stop."
    assert [a.help for a in sub._choices_actions] == ["frob the rig (signed)"]


def test_add_verb_refuses_a_docstring_without_the_command_line():
    with pytest.raises(ValueError, match="aeroctl NAME"):
        add_verb(_sub(), "Frob the rig.\n\nMore.")


def _source(verb: str) -> str:
    return open(importlib.import_module(f"aeroctl.verbs.{verb}").__file__).read()


# the verbs whose parser add_verb makes (the others still pass their texts to add_parser)
FROM_DOCSTRING = [v for v in all_verbs() if "sub.add_parser(" not in _source(v)]


def test_the_ops_verbs_take_their_texts_from_the_docstring():
    assert {"arm", "disarm", "excite", "reset", "save", "upload"} <= set(FROM_DOCSTRING)


@pytest.mark.parametrize("verb", FROM_DOCSTRING)
def test_a_verbs_help_is_its_module_docstring(verb):
    mod = importlib.import_module(f"aeroctl.verbs.{verb}")
    parser = build_parser((verb,))
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    first, _, rest = mod.__doc__.strip().partition("\n")
    assert first.startswith(f"``aeroctl {verb}")
    assert [a.help for a in sub._choices_actions] == [first.split("``: ", 1)[1]]
    words = " ".join(rest.split())
    if "{" not in words:
        assert sub.choices[verb].description == words
    else:  # a field filled in from a constant or the policy table
        assert "{" not in sub.choices[verb].description
