"""The lock files under requirements/ agree with pyproject.toml, with each other and with this environment.

``make``, ``.ci/run`` and the Dockerfile install from them with ``--require-hashes``; ``make lock``
re-resolves them.
"""

from __future__ import annotations

import re
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.markers import Marker

ROOT = Path(__file__).resolve().parents[1]
LOCKS = {name: ROOT / "requirements" / f"{name}.lock" for name in ("controller", "simulator", "dev")}
# which extras of pyproject.toml each lock resolves (the core dependencies are in all three)
EXTRAS = {
    "controller": ("postgres",),
    "simulator": ("sim", "reproduce"),
    "dev": ("sim", "reproduce", "postgres", "dev"),
}


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


# name==version [; marker] --hash=sha256:... (continuation lines joined)
_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;]+)\s*(?:;\s*(.*?))?\s*((?:--hash=\S+\s*)*)$")


def _pins(path: Path) -> dict[str, tuple[str, int, Marker | None]]:
    """Locked packages -> (version, number of hashes, environment marker or None)."""
    text = path.read_text().replace("\\\n", " ")
    out = {}
    for line in text.splitlines():
        m = re.match(
            r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;]+)\s*(?:;\s*(.*?))?\s*((?:--hash=\S+\s*)*)$", line
        )
        if m:
            marker = Marker(m.group(3)) if m.group(3) else None
            out[_canonical(m.group(1))] = (m.group(2), m.group(4).count("--hash=sha256:"), marker)
    return out


def _requirement_names(specs: list[str]) -> set[str]:
    names = set()
    for spec in specs:
        name = _canonical(re.match(r"[A-Za-z0-9._-]+", spec).group(0))  # type: ignore[union-attr]
        if name != "pvdr":
            names.add(name)
    return names


@pytest.fixture(scope="module")
def project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


@pytest.fixture(scope="module")
def pins() -> dict[str, dict[str, tuple[str, int, Marker | None]]]:
    return {name: _pins(path) for name, path in LOCKS.items()}


@pytest.mark.parametrize("lock", sorted(LOCKS))
def test_every_requirement_is_locked_with_a_hash(project, pins, lock):
    wanted = _requirement_names(project["dependencies"])
    for extra in EXTRAS[lock]:
        wanted |= _requirement_names(project["optional-dependencies"][extra])
    missing = wanted - set(pins[lock])
    assert not missing, f"{lock}.lock lacks {sorted(missing)}: run `make lock`"
    unhashed = [name for name, (_, n_hashes, _) in pins[lock].items() if n_hashes == 0]
    assert not unhashed, f"{lock}.lock: no hash for {unhashed}"


def test_the_locks_agree(pins):
    """A package locked in two files has the same version in both."""
    for lock in ("controller", "simulator"):
        for name, (version, _, _) in pins[lock].items():
            assert pins["dev"][name][0] == version, (
                f"{name}: {lock}.lock {version}, dev.lock {pins['dev'][name][0]}"
            )


def test_the_controller_lock_holds_no_simulator_dependency(project, pins):
    simulator_only = _requirement_names(project["optional-dependencies"]["sim"]) | {"dask", "distributed"}
    assert not simulator_only & set(pins["controller"]), simulator_only & set(pins["controller"])
    assert len(pins["controller"]) < len(pins["simulator"]) < len(pins["dev"])


def test_this_environment_is_the_dev_lock(pins):
    """`make` installed exactly the locked versions (a drifted environment is not this build)."""
    drift = {}
    for name, (version, _, marker) in pins["dev"].items():
        if marker is not None and not marker.evaluate():
            continue  # for another platform or Python
        try:
            installed = metadata.version(name)
        except metadata.PackageNotFoundError:
            installed = "not installed"
        if installed != version:
            drift[name] = (installed, version)
    assert not drift, f"installed != locked: {drift}"
