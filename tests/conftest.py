"""Shared fixtures.

``fmu_dir``: the plant and controller FMUs built once per test session into a
temporary folder by :func:`asteroid_hover.fmu_build.build_fmus` (a few seconds),
so tests never depend on a stale ``build/fmus``.
"""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    from asteroid_hover.fmu_build import build_fmus

    out = tmp_path_factory.mktemp("fmus_shared")
    build_fmus(out)
    return out
