"""pyNastran, the optional reader of Nastran decks (BDF), results (OP2) and matrices (OP4).

pyNastran 1.4.1, the newest release on PyPI, declares ``numpy<2`` and calls ``np.in1d``, which
NumPy 2.4 removed. It is installed with ``pip install --no-deps pyNastran==1.4.1`` beside the
``nastran`` extra (its other requirements), and :func:`pynastran` gives NumPy back the name
``in1d`` (as ``numpy.isin``, which is what ``in1d`` computed for the 1-D arrays pyNastran passes)
before importing it. See README "Optional extras".
"""

from __future__ import annotations

import contextlib
import importlib
import warnings

import numpy as np

from ..errors import InputError

INSTALL_HINT = ('pip install -e ".[nastran]" && pip install --no-deps "pyNastran==1.4.1" '
                "(see README, Optional extras)")


def pynastran(submodule: str):
    """Import ``pyNastran.<submodule>`` (e.g. ``"bdf.bdf"``, ``"op2.op2"``, ``"op4.op4"``).

    Raises :class:`~impmob_uq.errors.InputError` naming the install command when pyNastran is
    missing.
    """
    if not hasattr(np, "in1d"):  # removed in NumPy 2.4, still called by pyNastran 1.4.1
        np.in1d = np.isin
    try:
        return importlib.import_module(f"pyNastran.{submodule}")
    except ImportError as exc:
        raise InputError(f"Nastran files need pyNastran, which is not installed ({exc}); install it with "
                         f"{INSTALL_HINT}") from None


@contextlib.contextmanager
def quiet():
    """Silence pyNastran's NumPy deprecation warnings (``np.chararray`` and the like) and its
    log; wrap every call into pyNastran with it."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", FutureWarning)
        yield
