"""The generated C of the native FMUs: up to date, and equal to the Python it was traced from.

The C (``asteroid_hover/codegen/c``) is compiled with ``cc`` and called through ctypes on
the paper's parameters and on random states and parameter sets; each function is
compared with the Python function it was generated from.  The two evaluate the same
expressions in a different order (common subexpressions, sympy's normal form), so they
agree to round-off: 1e-13 relative to the size of the terms (the components of eq 9
are differences of terms ~1e3 times larger than some results, which the scale allows
for).
"""

from __future__ import annotations

import ctypes
from dataclasses import replace

import numpy as np
import pytest

from asteroid_hover.codegen import generate, layout
from asteroid_hover.core.components import ControllerComponent, derived_outputs
from asteroid_hover.core.controllers import LAW_CODES, HoveringController
from asteroid_hover.core.dynamics import Model, model_constants
from asteroid_hover.core.equilibrium import find_equilibrium
from asteroid_hover.core.params import (AXES, LOOP_GAIN_INDICES, PAPER_GAINS, Config, EquilibriumChoice, ParameterError,
                                        Shaping)
from asteroid_hover.core.scenarios import initial_state

from native_lib import NG, Body, Controller, Reference, arr, model_library, vec

RTOL = 1e-13


def test_generated_files_carry_the_sources_hash():
    """Each committed generated file records the sha256 of the traced Python sources it came from,
    so an edit to the equations without `python -m asteroid_hover.codegen` fails here. The full
    regeneration (minutes of sympy) is CI's: `.ci/run` regenerates and diffs the files."""
    digest = generate.source_hash()
    for path in generate.GENERATED:
        assert digest in path.read_text(encoding="utf-8"), \
            f"{path.name} is stale: run `python -m asteroid_hover.codegen` and commit"


@pytest.fixture(scope="module")
def lib():
    return model_library()


def _configs():
    rng = np.random.default_rng(7)
    # eq 66's gains and the roll gains eta5, eta9 (docs/control_laws.md 6.7: 5.13e-3 N m at the paper's asteroid)
    base = Config(shaping=Shaping.from_etas(**{f"eta{k}": v for k, v in PAPER_GAINS.items()}, eta5=5e-3, eta9=5e-3))
    yield base
    for axis in AXES[1:]:
        yield base.with_(equilibrium=EquilibriumChoice(axis=axis))
    for _ in range(2):  # other bodies: +-30 % on every parameter
        a, s = base.asteroid, base.spacecraft
        f = rng.uniform(0.7, 1.3, 9)
        yield base.with_(asteroid=replace(a, mu=a.mu * f[0], c20=a.c20 * f[1], c22=a.c22 * f[2],
                                          radius=a.radius * f[3], omega=a.omega * f[4]),
                         spacecraft=replace(s, mass=s.mass * f[5],
                                            inertia=(2.5e5 * f[6], 1.25e5 * f[6], 2.0e5 * f[6])))


def _body(cfg: Config) -> Body:
    a, s = cfg.asteroid, cfg.spacecraft
    return Body(arr([a.mu, a.c20, a.c22, a.radius, a.omega, s.mass, *s.inertia]), AXES.index(cfg.equilibrium.axis))


def _close(c, py, scale=None):
    py = np.atleast_1d(np.asarray(py, dtype=float))
    c = np.atleast_1d(c)
    scale = np.max(np.abs(py)) if scale is None else scale
    assert np.all(np.abs(c - py) <= RTOL * scale), (c, py, np.abs(c - py) / scale)


@pytest.mark.parametrize("cfg", list(_configs()), ids=lambda c: f"{c.equilibrium.axis}-{c.asteroid.mu:.4g}")
def test_c_model_equals_python(lib, cfg):
    model = Model(cfg.asteroid, cfg.spacecraft)
    ref = Reference()
    msg = ctypes.create_string_buffer(512)
    status = lib.ah_reference(ctypes.byref(_body(cfg)), ctypes.byref(ref), msg, 512)
    try:
        eq = find_equilibrium(cfg, model)
    except ParameterError as exc:  # no equilibrium on this axis: the same verdict and message
        assert status == -1 and msg.value.decode() == str(exc)
        return
    assert status == 0, msg.value
    k = ref.k
    _close(ref.k[:], list(model_constants(cfg.asteroid.mu, cfg.asteroid.c20, cfg.asteroid.c22, cfg.asteroid.radius,
                                          cfg.asteroid.omega, cfg.spacecraft.mass, *cfg.spacecraft.inertia).values()),
           scale=0)  # the constants are single products: exact, or within an ulp
    # R_e: both refine the root to ~4 eps; z_e and mu follow from it.
    assert abs(ref.R_e - eq.R_e) <= 1e-14 * eq.R_e
    _close(ref.z_e[:], eq.z_e)
    _close(ref.mu[:], eq.multipliers)

    rng = np.random.default_rng(1)
    lib.ah_hamiltonian.restype = ctypes.c_double
    lib.ah_energy_error.restype = ctypes.c_double
    z0 = initial_state(cfg, eq)
    zc = vec(lib.ah_initial_state, 18, arr(eq.z_e), ctypes.c_double(eq.R_e), arr(cfg.initial.rotation_deg),
             arr(cfg.initial.position_offset), ctypes.c_double(cfg.initial.rate_scale))
    _close(zc, z0)
    for _ in range(20):
        z = z0 + rng.normal(scale=0.02, size=18) * np.abs(z0).clip(1.0)
        u = rng.normal(size=6)
        _close(vec(lib.ah_rhs, 18, k, arr(z), arr(u)), model.rhs_list(z.tolist(), u.tolist()),
               scale=np.max(np.abs(model.rhs_list(z.tolist(), u.tolist()))) + 1.0)
        H = model.hamiltonian(z)
        assert abs(lib.ah_hamiltonian(k, arr(z)) - H) <= RTOL * 1e3  # terms of H ~ 1e3 J
        _close(vec(lib.ah_hamiltonian_gradient, 18, k, arr(z)), model.hamiltonian_gradient(z))
        _close(vec(lib.ah_plant_outputs, 10, k, arr(eq.z_e), arr(z)),
               derived_outputs(model, eq.z_e.tolist(), z.tolist()), scale=1e3)

    for law, code in LAW_CODES.items():
        for limits in ((np.inf, np.inf), (0.05, 0.02)):
            py = HoveringController(model, eq, cfg.shaping, replace(cfg.dissipation, law=law),
                                    max_torque=limits[0], max_force=limits[1])
            c = Controller(ref=ref, law=code)
            d = cfg.dissipation
            g = np.zeros(NG)
            for name, value in (("eta", [cfg.shaping.eta(i) for i in LOOP_GAIN_INDICES]), ("eta13_base", d.eta13_base),
                                ("eta13_growth", d.eta13_growth), ("eta13_time", d.eta13_time),
                                ("epsilon", d.epsilon), ("damping_w", d.damping_w), ("damping_v", d.damping_v),
                                ("max_torque", limits[0]), ("max_force", limits[1]),
                                ("robust_damping_w", d.robust_damping_w), ("robust_damping_v", d.robust_damping_v),
                                ("observer_l1", d.observer_l1), ("observer_l2", d.observer_l2),
                                ("dob_torque", d.dob_torque), ("dob_force", d.dob_force)):
                at, size = layout.CONTROLLER_DATA[name]
                g[at:at + size] = value
            c.g = arr(g)
            lib.ah_controller_finish(ctypes.byref(c))
            assert abs(c.g[layout.CONTROLLER_DATA["F_e"][0]] - py.energy_at_equilibrium) <= RTOL * 1e3
            for j in range(10):
                z = z0 + rng.normal(scale=0.01, size=18) * np.abs(z0).clip(1.0)
                t = 1e3 * j
                uc = (ctypes.c_double * 6)()
                c.have_x = 0  # law 3: its states start from this z, as py.initial_state(z)
                lib.ah_controller_output(ctypes.byref(c), ctypes.c_double(t), arr(z), uc)
                x = py.initial_state(z)
                up = py.control(t, z, x)
                # T sums cross products b x g_b; the largest is R x g_R = -R x F (|R| ~ 1e3 m).
                _close(np.array(uc[:]), up, scale=np.linalg.norm(z[12:15]) * np.max(np.abs(up[3:])) + 1e-12)
                if py.n_states:  # the observers' RK4 step (core.components) over 500 s, 5 sub-steps
                    _close(np.array(c.x[:]), x)
                    comp = ControllerComponent(py)
                    comp.set_inputs(z)
                    comp.do_step(t, 500.0)
                    assert lib.ah_controller_step(ctypes.byref(c), ctypes.c_double(t), ctypes.c_double(500.0),
                                                  arr(z), ctypes.create_string_buffer(512), 512) == 0
                    _close(np.array(c.x[:]), comp.states, scale=np.abs(comp.states).max())
                lib.ah_controller_energy_error.restype = ctypes.c_double
                e = lib.ah_controller_energy_error(ctypes.byref(c), arr(z))
                assert abs(e - py.energy_error(z)) <= RTOL * 1e3
