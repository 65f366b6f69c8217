"""One worked-out setup: a config with its model, relative equilibrium and initial state; a dispersed insertion.

Every consumer of a config (the in-process simulator, the FMU co-simulation, the
SSP writer, the FMU start values, the linear analysis, the report, the studies)
takes a :class:`Setup`, so that the equilibrium of eq 16 is found once per config
and the same z_e and z0 flow down to all of them.

Examples
--------
>>> from asteroid_hover.core.setup import Setup
>>> from asteroid_hover.io import PAPER_CONFIG
>>> setup = Setup.load(PAPER_CONFIG)
>>> round(float(setup.equilibrium.R_e), 1)
1156.5
>>> setup.controller("paper").dissipation.law
'paper'
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .controllers import HoveringController, make_controller
from .dynamics import Model
from .environment.build import truth_plant
from .equilibrium import Equilibrium, find_equilibrium
from .gravity.build import model_for
from .params import Config, ParameterError, load_config
from .scenarios import Scenario, initial_state

__all__ = ["AROUND", "Setup", "dispersed_state"]

#: The nominal insertions a dispersed start is drawn about (:meth:`Setup.nominal`): the config's
#: ``[initial]`` (eq 67) or z_e.
AROUND = ("initial", "equilibrium")


@dataclass(frozen=True)
class Setup:
    """A config worked out once.

    Attributes
    ----------
    config : Config
        The validated parameters.
    model : Model
        The dynamics of eq 9 for the config's asteroid, spacecraft and gravity field
        (a :class:`~.gravity.mutual.FieldModel` for the truth fields).
    equilibrium : Equilibrium
        The relative equilibrium z_e on the configured axis (eqs 12-17).
    z0 : ndarray, shape (18,)
        The initial state of ``[initial]`` (eq 67 offsets from z_e, or explicit).
    truth : Model or ForcedModel or None
        The plant of the truth environment when it differs from the design model (``[design]``
        names another field, or ``[srp]``/``[tide]`` are on): ``model``, ``equilibrium`` and the
        controllers are then the design's (its z_e the commanded point) and the plant flies in
        ``truth`` (:class:`~.environment.plant.ForcedModel` with forces).  None: the plant is ``model``.
    """

    config: Config
    model: Model
    equilibrium: Equilibrium
    z0: np.ndarray
    truth: Any = None

    @classmethod
    def from_config(cls, config: Config) -> "Setup":
        """Work out the model, the equilibrium and the initial state of ``config`` (the design's: the
        config's own unless ``[design]`` or the forces set the truth apart) and the truth plant."""
        design = config.design_config()
        model = model_for(design)
        eq = find_equilibrium(design, model)
        truth = None if design is config else truth_plant(config)
        return cls(config, model, eq, initial_state(config, eq), truth)

    @classmethod
    def of(cls, config: "Config | Setup") -> "Setup":
        """``config`` itself if it is a setup, else its setup (for functions taking either)."""
        return config if isinstance(config, Setup) else cls.from_config(config)

    @classmethod
    def load(cls, path: str | Path) -> "Setup":
        """:func:`~asteroid_hover.core.params.load_config` then :meth:`from_config`."""
        return cls.from_config(load_config(path))

    @property
    def plant(self) -> Any:
        """The plant the spacecraft flies in: ``truth``, or the design ``model`` itself."""
        return self.model if self.truth is None else self.truth

    @property
    def z_e(self) -> np.ndarray:
        """The equilibrium state z_e (18,)."""
        return self.equilibrium.z_e

    def nominal(self, around: str = "initial") -> np.ndarray:
        """The nominal insertion of :data:`AROUND` (a copy): ``z0`` (the config's ``[initial]``, eq 67)
        for "initial", z_e for "equilibrium"."""
        if around not in AROUND:
            raise ParameterError(f"around: must be 'initial' or 'equilibrium', got {around!r}")
        return (self.z0 if around == "initial" else self.z_e).copy()

    def controller(self, law: str | None = None, shaping: bool = True) -> HoveringController:
        """The config's controller; ``law`` overrides ``[dissipation] law``, ``shaping=False``
        gives the uncontrolled system (zero artificial potential)."""
        return make_controller(self.config, law=law, model=self.model, equilibrium=self.equilibrium,
                               shaping=shaping)

    def scenario_controller(self, scenario: Scenario) -> HoveringController:
        """The controller a scenario runs (its law, with or without shaping)."""
        return self.controller(scenario.law, scenario.shaping)


def dispersed_state(plant: Any, model: Model, z_nom: np.ndarray, p: Mapping[str, float]) -> np.ndarray:
    """The dispersed insertion of a Monte Carlo case: ``z_nom``'s triad turned by the rotation vector
    (``rx_deg``, ``ry_deg``, ``rz_deg``) [deg], its position moved by (``dx_m``, ``dy_m``, ``dz_m``) [m], the
    angular velocity and the velocity of ``model`` (the nominal spacecraft) changed by (``wx_rad_s`` ...)
    [rad/s] and (``vx_m_s`` ...) [m/s]; the momenta are ``plant``'s (its inertia and mass)."""
    from scipy.spatial.transform import Rotation  # not at import: the light commands load this module

    z = np.array(z_nom, dtype=float)
    rot = Rotation.from_rotvec(np.deg2rad([p["rx_deg"], p["ry_deg"], p["rz_deg"]]))
    for blk in (slice(3, 6), slice(6, 9), slice(9, 12)):
        z[blk] = rot.apply(z_nom[blk])
    z[12:15] += [p["dx_m"], p["dy_m"], p["dz_m"]]
    z[0:3] = plant.inertia * (z_nom[0:3] / model.inertia + [p["wx_rad_s"], p["wy_rad_s"], p["wz_rad_s"]])
    z[15:18] = plant.m * (z_nom[15:18] / model.m + np.array([p["vx_m_s"], p["vy_m_s"], p["vz_m_s"]]))
    return z
