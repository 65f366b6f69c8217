"""Which engine runs an in-process simulation: the compiled core or the Python reference.

``engine=None`` (the default of :func:`asteroid_hover.simulate`) takes the compiled engine
when the library builds (a C compiler is found) and the controller is one it runs, else
the Python engine (without a compiler: after one warning per process,
:class:`~.build.CompiledEngineWarning`).  ``"compiled"`` insists (a clear error when it
cannot run), ``"python"`` never builds anything.

``method`` (:func:`resolve_method`) is the compiled engine's integrator: "auto" (its
default: DOP853, and RODAS4 with the loop's analytic Jacobian on the stiff stretches,
docs/stiff.md), "dop853" or "rosenbrock".  The Python engine integrates with DOP853 only
(its ensembles hand stiff cases to ``stiff_fallback``).
"""

from __future__ import annotations

from typing import Any, Sequence

from ..core.controllers import HoveringController
from ..core.dynamics import Model
from ..core.environment.plant import ForcedModel
from ..core.params import ParameterError
from . import loop
from .library import library, unsupported, unsupported_model

__all__ = ["ENGINES", "METHODS", "resolve_engine", "resolve_method", "resolve_truth_engine", "truth_unsupported",
           "TRUTH_FIELD_PYTHON_ONLY"]

#: The in-process engines (the ``engine`` of results' stats).
ENGINES = ("compiled", "python")
#: The compiled engine's integration methods, those of the loop (the Python engine: "dop853").
METHODS = tuple(loop.METHODS)


def resolve_engine(engine: str | None, controller: HoveringController | None = None) -> str:
    """``"compiled"`` or ``"python"`` for the requested ``engine`` (None: the compiled one when available).

    Raises
    ------
    ParameterError
        An unknown engine, or ``"compiled"`` where it cannot run (no C compiler, or a
        controller the generated C does not cover), naming the reason.
    """
    if engine not in (None, *ENGINES):
        raise ParameterError(f"engine: must be one of {', '.join(ENGINES)} (or None: compiled when available), "
                             f"got {engine!r}")
    if engine == "python":
        return "python"
    why = unsupported(controller) if controller is not None else None
    if why is not None:
        if engine == "compiled":
            raise ParameterError(f"engine compiled: cannot run this controller: {why}; use engine python")
        return "python"
    if library() is None:
        if engine == "compiled":
            raise ParameterError("engine compiled: no C compiler to build it with (install one, e.g. gcc, or set "
                                 "CC); use engine python")
        return "python"
    return "compiled"


#: Why the compiled engine cannot run a truth plant in a truth field with the forces.
TRUTH_FIELD_PYTHON_ONLY = ("the truth environment's gravity field with the Sun's tide and SRP runs on the Python "
                           "engine (the compiled engine has eq 7 with the forces, or a truth field without them)")
#: Why a single run (simulate) with the forces runs on the Python engine.
TRUTH_RUN_PYTHON_ONLY = ("the truth environment's forces ([srp], [tide]) run on the Python engine in a single run "
                         "(the ensemble and the Monte Carlo run them compiled)")


def truth_unsupported(plants: Sequence[Any], single: bool = False) -> str | None:
    """Why the compiled engine cannot run these truth plants (None: it can).

    It runs eq 9 in eq 7's field or in a truth field the generated C has (:func:`unsupported_model`),
    and in the ensembles (not in a ``single`` run, simulate) eq 7 with the forces of
    :class:`~asteroid_hover.core.environment.plant.ForcedModel`.
    """
    for p in plants:
        if isinstance(p, ForcedModel):
            if single:
                return TRUTH_RUN_PYTHON_ONLY
            if getattr(p.base, "field", None) is not None:
                return TRUTH_FIELD_PYTHON_ONLY
        elif not isinstance(p, Model):
            return f"the truth plant {type(p).__name__} is not eq 9 of a model"
        elif (why := unsupported_model(p)) is not None:
            return f"the truth plant {why}"
    return None


def resolve_truth_engine(engine: str | None, why_not: str | None, controller: HoveringController | None = None) -> str:
    """The engine of a run in a truth environment (a plant apart from the design model: another field,
    SRP, the tide).  ``why_not``: why the compiled engine cannot run its plant (:func:`truth_unsupported`;
    None: it can, and the plant runs where its ``controller`` does, :func:`resolve_engine`); else the
    Python engine.

    Raises
    ------
    ParameterError
        An unknown engine, or ``"compiled"`` where it cannot run.
    """
    if why_not is None:
        return resolve_engine(engine, controller)
    if engine == "compiled":
        raise ParameterError(f"engine compiled: {why_not}; use engine python")
    return resolve_engine("python" if engine is None else engine)


def resolve_method(method: str | None, engine: str) -> str:
    """The integration method of a run on ``engine`` (a resolved one): None gives "auto" on the
    compiled engine and "dop853" on the Python one.

    Raises
    ------
    ParameterError
        An unknown method, or a stiff one ("auto", "rosenbrock") on the Python engine.
    """
    if method not in (None, *METHODS):
        raise ParameterError(f"method: must be one of {', '.join(METHODS)} (or None: auto on the compiled engine), "
                             f"got {method!r}")
    if engine == "python":
        if method not in (None, "dop853"):
            raise ParameterError(f"method {method}: the Python engine integrates with dop853 only (the stiff method "
                                 "is the compiled engine's); use engine compiled")
        return "dop853"
    return method or "auto"
