"""The FMU slave sources (``fmu_src/``), installed as :mod:`asteroid_hover.fmu.slaves`.

They import pythonfmu and run only inside the FMUs that
:func:`asteroid_hover.fmu.build.build_fmus` makes from them; nothing imports them here.
"""
