"""The model: what the FMUs bundle (numpy and scipy only, relative imports only).

Parameters, the dynamics of eq 9, the relative equilibria, the control laws, the
integrator, the scenarios, the co-simulation components, the worked-out
:class:`~.setup.Setup` and the mapping to FMU parameters.
"""

__version__ = "0.1.0"
