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


def test_tool_main_checks_the_count_and_turns_a_user_error_into_one_line(capsys):
    from aeroctl.cliutil import tool_main
    from aeroctl.errors import UserError

    seen = []
    assert tool_main(["a", "b"], "python -m aeroctl.x A B", (2,), lambda a, b: seen.append((a, b)), "x") == 0
    assert seen == [("a", "b")]
    assert tool_main(["a"], "python -m aeroctl.x A B", (2,), seen.append, "x") == 2
    assert capsys.readouterr().err == "usage: python -m aeroctl.x A B\n"
    assert tool_main(["-h", "b"], "python -m aeroctl.x A B", (2,), seen.append, "x", no_options=True) == 2
    assert capsys.readouterr().err.startswith("usage: ") and seen == [("a", "b")]

    def fail(a, b):
        raise UserError("no such file")

    assert tool_main(["a", "b"], "u", (2,), fail, "x") == 2
    assert tool_main(["a", "b"], "u", (2,), fail, "x", error_exit=1) == 1
    assert capsys.readouterr().err == "x: error: no such file\nx: error: no such file\n"
