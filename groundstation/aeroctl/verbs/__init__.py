"""CLI verbs: each module here defines ``register(subparsers)`` and is found automatically.

A verb module adds one sub-parser and sets ``func`` to a callable taking the parsed
arguments and returning an exit code (0 on success). Verbs are thin: the work is done by a
library function elsewhere in the package, so tests call that directly.
"""
