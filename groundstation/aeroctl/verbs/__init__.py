"""CLI verbs: each module here defines ``register(subparsers)`` and is found automatically.

A verb module adds one sub-parser and sets ``func`` to a callable taking the parsed
arguments and returning an exit code (0 on success). Verbs are thin: the work is done by a
library function elsewhere in the package, so tests call that directly.

Every verb module has the same two entry points, documented here once (their options and
behaviour are the verb's ``--help``, not a Python API):

``register(sub)``
    ``sub`` : the ``argparse`` sub-parsers of ``aeroctl``; adds the verb's parser and sets
    its ``func`` (usually the module's ``run``).
``run(args)``
    ``args`` : the parsed ``argparse.Namespace``; returns the exit code (errors are raised
    as :class:`aeroctl.errors.UserError`, which carries its own).
"""
