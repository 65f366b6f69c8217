"""The project's parameter files (``models/``), installed as :mod:`asteroid_hover.models`."""
