"""The packaging check: a wheel, installed non-editably, runs the CLI from any folder.

Builds a wheel from a copy of the sources that a wheel is made of (pyproject.toml,
README.md, toolbox/src, fmu_src, models), installs it with ``--no-deps`` into a fresh
venv outside the repository, as a plain ``pip install`` leaves it (no extras), and from an
unrelated working directory runs ``build-fmus``, ``stability --config paper``, ``presets``,
a short ``cosim``, ``simulate`` on the compiled engine, and the studies, which without the
``studies`` extra must say so in one line before any work; a second venv with the extras
runs a small stability map from the same wheel.

The fresh venvs take the *dependencies* (numpy, scipy, fmpy, pythonfmu, ...) from the
test's own environment through a ``.pth`` line (its folders are appended to
``sys.path``; the ``.pth`` files there, among them the editable install's finder, are
not processed), so no download is needed and the check stays at about 20 s; for the
plain venv the folder is a copy of links without the extras' packages (:data:`EXTRAS`).
The package itself, its slave sources and its parameter files come from the wheel alone
(asserted).  Marked ``slow`` and ``packaging``; it is part of ``make test``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import site
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

from asteroid_hover.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
#: What the wheel is built from (pyproject.toml maps fmu_src/ and models/ into the package).
WHEEL_SOURCES = ("pyproject.toml", "README.md", "toolbox/src", "fmu_src", "models")
#: The packages of the optional extras (studies, cosim, codegen): absent after a plain `pip install`, so the
#: FMU build, the analyses and the simulations below run without sympy, as a user's plain install does.
EXTRAS = ("pandas", "pyarrow", "dask", "distributed", "libcosimpy", "sympy")

pytestmark = [pytest.mark.slow, pytest.mark.packaging]


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict[str, Path]:
    """A wheel built from the sources, installed into a fresh venv; its paths."""
    base = tmp_path_factory.mktemp("packaging")
    assert ROOT not in base.parents
    src = base / "src"
    for rel in WHEEL_SOURCES:
        origin, target = ROOT / rel, src / rel
        if origin.is_dir():
            shutil.copytree(origin, target, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(origin, target)
    dist = base / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
          "--disable-pip-version-check", "-w", str(dist), str(src)], cwd=base)
    (wheel,) = dist.glob("asteroid_hover-*.whl")

    # the dependencies without the extras: links to everything else of this environment
    plain = base / "dependencies"
    plain.mkdir()
    for folder in map(Path, site.getsitepackages()):
        for entry in folder.iterdir():
            if re.split(r"[-.]", entry.name)[0].lower() not in EXTRAS and not (plain / entry.name).exists():
                (plain / entry.name).symlink_to(entry)
    work = base / "elsewhere"
    work.mkdir()
    return {"wheel": wheel, **_venv(base / "venv", wheel, [plain]), "work": work}


def _venv(env_dir: Path, wheel: Path, dependencies: list[Path]) -> dict[str, Path]:
    """A fresh venv with the wheel installed and ``dependencies`` appended to its path; its paths."""
    venv.EnvBuilder(with_pip=False, clear=True).create(env_dir)
    python = env_dir / "bin" / "python"
    purelib = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                        cwd=env_dir).strip())
    # the dependencies, appended after the venv's own site-packages
    (purelib / "_test_dependencies.pth").write_text("\n".join(map(str, dependencies)) + "\n")
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet", "--no-deps", "--no-index",
          "--disable-pip-version-check", str(wheel)], cwd=env_dir)
    return {"python": python, "cli": env_dir / "bin" / "asteroid-hover", "purelib": purelib}


@pytest.fixture(scope="module")
def with_studies(installed, tmp_path_factory) -> dict[str, Path]:
    """The same wheel in a venv with the extras too (`pip install 'asteroid-hover[studies]'`)."""
    return _venv(tmp_path_factory.mktemp("packaging_studies") / "venv", installed["wheel"],
                 [Path(p) for p in site.getsitepackages()])


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}


def _run(cmd: list[str], cwd: Path, timeout: float = 300, env: dict[str, str] | None = None) -> str:
    proc = subprocess.run(cmd, cwd=cwd, env=env or _env(), capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def test_wheel_carries_the_run_time_files(installed):
    with zipfile.ZipFile(installed["wheel"]) as zf:
        names = set(zf.namelist())
    for required in ("asteroid_hover/fmu/slaves/asteroid_spacecraft.py", "asteroid_hover/fmu/slaves/hovering_controller.py",
                     "asteroid_hover/fmu/slaves/slave_base.py", "asteroid_hover/models/paper.toml",
                     "asteroid_hover/models/asteroids/eros.toml", "asteroid_hover/compiled/loop.py"):
        assert required in names
    from asteroid_hover.compiled.build import HEADERS, SOURCES  # what the compiled engine builds at run time

    for name in SOURCES + HEADERS:
        assert f"asteroid_hover/codegen/c/{name}" in names, name


def test_the_installed_package_is_the_wheel(installed):
    where = _run([str(installed["python"]), "-c", "import asteroid_hover, asteroid_hover.io as io; "
                  "print(asteroid_hover.__file__); print(io.PAPER_CONFIG)"], cwd=installed["work"]).split()
    assert all(Path(p).is_relative_to(installed["purelib"]) for p in where), where


def test_build_fmus_from_an_unrelated_folder(installed, tmp_path):
    """Both kinds: the pythonfmu FMUs, and the native ones compiled from the C the wheel carries (for linux64
    alone, ``--platforms``: the same C's win64 build is the session's, run under wine in
    tests/test_native_host.py), into a fresh cache (the shared objects too: fmu/native.py)."""
    cache = tmp_path / "cache"
    out = _run([str(installed["cli"]), "build-fmus", "--out", "fmus", "--platforms", "linux64"], cwd=installed["work"],
               env={**_env(), "ASTEROID_HOVER_CACHE": str(cache)})
    assert [p.name.split("-")[:2] for p in cache.iterdir() if p.is_dir()] == [["native", "objects"]]
    fmus = [installed["work"] / line.strip() for line in out.splitlines() if line.startswith("  ")]
    names = ["AsteroidSpacecraft.fmu", "HoveringController.fmu"]
    assert [f.relative_to(installed["work"] / "fmus").as_posix() for f in fmus] == [
        *names, *(f"native/{v}/{n}" for v in ("fmi2", "fmi3") for n in names)]
    assert all(f.is_file() for f in fmus)
    assert "native FMUs (compiled C, linux64, sources/ inside" in out
    for f in fmus[2:]:
        with zipfile.ZipFile(f) as z:
            assert {n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")} == {
                "linux64" if "/fmi2/" in f.as_posix() else "x86_64-linux"}, f


def test_stability_of_the_shipped_paper_case(installed, capsys):
    """The installed CLI's numbers equal the source tree's (same code, same shipped file)."""
    got = json.loads(_run([str(installed["cli"]), "stability", "--config", "paper", "--json"], cwd=installed["work"]))
    assert main(["stability", "--config", str(ROOT / "models" / "paper.toml"), "--json"]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert Path(got.pop("config")).is_relative_to(installed["purelib"])
    ref.pop("config")
    assert got == ref
    assert got["stable_controlled"] and not got["stable"]  # the paper's section 6 verdicts


def test_presets_from_an_unrelated_folder(installed, capsys):
    got = json.loads(_run([str(installed["cli"]), "presets", "--json"], cwd=installed["work"]))
    assert main(["presets", "--json", *sorted(str(p) for p in (ROOT / "models" / "asteroids").glob("*.toml"))]) == 0
    ref = json.loads(capsys.readouterr().out)
    strip = lambda rows: [{k: v for k, v in r.items() if k not in ("file", "config")} for r in rows]  # noqa: E731
    assert strip(got) == strip(ref)
    assert {r["preset"] for r in got} == {"bennu", "eros", "itokawa", "kleopatra"}


def test_short_cosim_from_an_unrelated_folder(installed, tmp_path):
    if not (installed["work"] / "fmus" / "HoveringController.fmu").is_file():  # run alone (-k)
        test_build_fmus_from_an_unrelated_folder(installed, tmp_path)
    _run([str(installed["cli"]), "cosim", "--config", "paper", "--scenario", "shaping", "--t-end", "20",
          "--fmu-dir", "fmus", "--out", "out", "--no-figures", "--no-progress"], cwd=installed["work"])
    summary = json.loads((installed["work"] / "out" / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["t_end"] == 20.0
    assert (installed["work"] / "out" / "timeseries.csv").is_file()


def test_compiled_engine_from_an_unrelated_folder(installed, tmp_path):
    """The installed package builds its compiled engine from the C the wheel carries, into a fresh cache."""
    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    cache = tmp_path / "cache"
    env = {**_env(), "ASTEROID_HOVER_CACHE": str(cache)}
    proc = subprocess.run([str(installed["cli"]), "simulate", "--config", "paper", "--scenario", "damping",
                           "--t-end", "2000", "--engine", "compiled", "--out", "sim", "--no-figures", "--quiet"],
                          cwd=installed["work"], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((installed["work"] / "sim" / "summary.json").read_text())
    assert summary["engine"] == "compiled" and summary["status"] == "ok"
    assert [p.suffix for p in cache.iterdir()] == [".so"]


def test_the_plain_install_has_no_extras(installed):
    """The venv is what a plain `pip install` gives: the extras' packages cannot be imported."""
    probe = "import importlib.util as u; print([m for m in %r if u.find_spec(m)])" % (EXTRAS,)
    assert _run([str(installed["python"]), "-c", probe], cwd=installed["work"]).strip() == "[]"


@pytest.mark.parametrize("command", [
    ["map-stability", "--grid", "sigma_x=0:0.5:2", "--grid", "sigma_y=0:0.5:2"],
    ["gain-study", "--no-simulate"],
    ["monte-carlo", "-n", "2"],
    ["saturation", "-n", "1"],
    ["presets", "--config", "eros"],
])
def test_studies_from_the_plain_wheel_name_their_extra(installed, command):
    """Without the studies extra: one line naming it, exit 2, before any work (nothing written)."""
    out = installed["work"] / f"study-{command[0]}"
    proc = subprocess.run([str(installed["cli"]), *command, "--out", str(out)], cwd=installed["work"], env=_env(),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and proc.stdout == "", proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "pip install 'asteroid-hover[studies]'" in proc.stderr
    assert not out.exists()


def test_studies_from_the_wheel_with_the_extra(with_studies, installed):
    """With the extra installed, the same wheel runs a study from an unrelated folder."""
    work = installed["work"]
    _run([str(with_studies["cli"]), "map-stability", "--grid", "sigma_x=0:0.5:2", "--grid", "sigma_y=0:0.5:2",
          "--backend", "serial", "--out", "map", "--no-figures", "--no-progress"], cwd=work)
    summary = json.loads((work / "map" / "summary.json").read_text())
    assert summary["cases"] == 4 and summary["errors"] == 0 and (work / "map" / "table.parquet").is_file()
