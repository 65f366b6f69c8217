"""The compiled core in-process: the generated C of :mod:`asteroid_hover.codegen` as a library.

The native FMUs' C (the equations generated from the core's Python, the DOP853 loop, the
plant and controller numerics) plus the closed loop of ``codegen/c/ah_loop.c``, compiled
on first use into a per-user cache (:mod:`.build`) and called through ctypes
(:mod:`.library`): :mod:`.loop` runs whole closed-loop runs of N cases in C (continuous
mode; the GIL released, so threads share a batch), :mod:`.components` are the plant and
the controller as co-simulation components (for :func:`asteroid_hover.coupling.run_coupled`),
:mod:`.coupled` couples them in one C call (``ah_coupled.c``, the same master in C: the
sampled mode), :mod:`.engine` picks the engine.  Without a C compiler everything runs
through the Python engine (one warning).
"""
