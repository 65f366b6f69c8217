"""asteroid-hover: orbit-attitude hovering of a rigid spacecraft at the relative
equilibria of a uniformly rotating asteroid (Wang & Xu, non-canonical Hamiltonian
structure, energy-Casimir stability, potential shaping plus energy dissipation).
"""

__version__ = "0.1.0"
