"""asteroid-hover: orbit-attitude hovering of a rigid spacecraft at the relative
equilibria of a uniformly rotating asteroid (Wang & Xu, non-canonical Hamiltonian
structure, energy-Casimir stability, potential shaping plus energy dissipation).

What a script needs is here; the subpackages hold the rest (see docs/architecture.md).

Examples
--------
>>> import asteroid_hover as ah
>>> setup = ah.Setup.load(ah.PAPER_CONFIG)
>>> ah.analyse(setup.model, setup.equilibrium).stable      # the paper: unstable uncontrolled
False
>>> res = ah.simulate(setup, "shaping", t_end=200.0, progress=False)
>>> res.status
'ok'
>>> la = ah.LinearAnalysis(setup)
>>> bool(la.case("damping").max_real_part < 0)
True
"""

from .analysis.energy_casimir import StabilityResult, analyse
from .analysis.linear import LinearAnalysis
from .core import __version__
from .core.dynamics import Model
from .core.equilibrium import Equilibrium, find_equilibrium
from .core.params import Config, ParameterError, load_config
from .core.scenarios import Scenario, get_scenario
from .core.setup import Setup
from .cosim.run import cosimulate
from .io import PAPER_CONFIG, PRESET_DIR
from .sim.results import SimulationResult
from .sim.simulate import simulate

__all__ = [
    "__version__", "PAPER_CONFIG", "PRESET_DIR", "Config", "ParameterError", "load_config", "Model",
    "Equilibrium", "find_equilibrium", "Setup", "Scenario", "get_scenario", "simulate", "SimulationResult",
    "cosimulate", "LinearAnalysis", "StabilityResult", "analyse",
]
