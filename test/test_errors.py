"""Every error the package raises on bad input derives from :class:`TopoSpnError`, so a
command catches that one type and prints the message: an error class added without the
base would escape a command as a traceback. Found by importing every module of topo_spn, so
a new error class is checked without being listed here."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import topo_spn
from topo_spn.errors import TopoSpnError
from topo_spn.graph.partition import PartitionError
from topo_spn.models.superseded import Superseded

# Errors that signal a bug, not bad input: deliberately no TopoSpnError, so that a command
# lets them surface as a traceback instead of reporting them as the user's mistake.
BUG_ERRORS: frozenset[type[Exception]] = frozenset({PartitionError})
# Control flow, not an error at all: inference asked to stop (the node starts on the newer map).
SIGNALS: frozenset[type[Exception]] = frozenset({Superseded})

# What existing ``except`` clauses catch the package's errors as (kept as second bases).
BUILTIN_BASES = (ValueError, RuntimeError, OSError)


def package_errors() -> list[type[Exception]]:
    """Every exception class defined in a module of topo_spn, each module imported."""
    errors: list[type[Exception]] = []
    for info in pkgutil.walk_packages(topo_spn.__path__, f"{topo_spn.__name__}."):
        module = importlib.import_module(info.name)
        errors += [
            cls
            for _, cls in inspect.getmembers(module, inspect.isclass)
            if issubclass(cls, Exception) and cls.__module__ == module.__name__
        ]
    return errors


def _name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


ERRORS = package_errors()


def test_the_walk_finds_the_errors() -> None:
    # Guards the walk itself: an empty list would pass the parametrized tests vacuously.
    assert TopoSpnError in ERRORS
    assert BUG_ERRORS | SIGNALS <= set(ERRORS)


@pytest.mark.parametrize("error", ERRORS, ids=_name)
def test_every_input_error_is_a_topo_spn_error(error: type[Exception]) -> None:
    assert issubclass(error, TopoSpnError) != (error in BUG_ERRORS | SIGNALS)


@pytest.mark.parametrize(
    "error",
    [e for e in ERRORS if not e.__module__.endswith(".errors") and e not in SIGNALS],
    ids=_name,
)
def test_raised_errors_keep_a_builtin_base(error: type[Exception]) -> None:
    # The bases in the ``errors`` modules are exempt: most are only caught, never raised.
    assert issubclass(error, BUILTIN_BASES)
