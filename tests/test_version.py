"""The version has one source, the Cargo workspace: Cargo.toml -> wheel metadata (maturin) ->
``_core.__version__`` -> ``dags_slam.__version__`` -> ``dags-slam --version``."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import dags_slam

REPO = Path(__file__).resolve().parents[1]


def cargo_workspace_version() -> str:
    text = (REPO / "Cargo.toml").read_text()
    try:
        import tomllib
    except ImportError:  # Python < 3.11: the [workspace.package] table by hand
        match = re.search(r"^\[workspace\.package\][^\[]*?^version\s*=\s*\"([^\"]+)\"", text,
                          re.MULTILINE | re.DOTALL)
        assert match, "no version in Cargo.toml [workspace.package]"
        return match.group(1)
    return tomllib.loads(text)["workspace"]["package"]["version"]


def test_version_is_the_cargo_workspace_version():
    from dags_slam import _core

    version = cargo_workspace_version()
    assert _core.__version__ == version
    assert dags_slam.__version__ == version


def test_cli_version_prints_it():
    out = subprocess.run([sys.executable, "-m", "dags_slam", "--version"], capture_output=True,
                         text=True, check=True, cwd=REPO)
    assert out.stdout.strip() == f"dags-slam {cargo_workspace_version()}"
    assert out.stderr == ""


def test_pyproject_takes_the_version_from_cargo():
    text = (REPO / "pyproject.toml").read_text()
    assert re.search(r'^dynamic\s*=\s*\["version"\]', text, re.MULTILINE)
    assert not re.search(r"^version\s*=", text, re.MULTILINE)


def test_changelog_has_the_version():
    text = (REPO / "CHANGELOG.md").read_text()
    assert f"## [{cargo_workspace_version()}]" in text


class _ForeignDist:
    """Metadata of another dags-slam install (site-packages), not of the files imported."""

    version = "0.0.1"

    def locate_file(self, path):
        return Path("/nonexistent/site-packages") / path


def test_foreign_install_metadata_is_not_taken(monkeypatch):
    # A source tree run with PYTHONPATH=python beside an older install: the version is the one
    # of the compiled core next to these sources, not the other install's metadata.
    from dags_slam import _core

    monkeypatch.setattr(metadata, "distribution", lambda name: _ForeignDist())
    assert dags_slam._find_version() == _core.__version__


def test_own_install_metadata_is_taken(monkeypatch):
    class OwnDist(_ForeignDist):
        version = "9.9.9"

        def locate_file(self, path):
            return Path(dags_slam.__file__).resolve().parents[1] / path

    monkeypatch.setattr(metadata, "distribution", lambda name: OwnDist())
    assert dags_slam._find_version() == "9.9.9"


def test_version_lookup_does_not_import_the_core_in_an_install():
    # With the metadata describing the imported files (an installed wheel), neither importing the
    # package nor reading its version loads the compiled core; in a source tree it does.
    code = (
        "import sys, dags_slam; v = dags_slam.__version__;"
        "print(v, 'dags_slam._core' in sys.modules, dags_slam.__file__)"
    )
    # cwd="/" so nothing is imported from the working directory; a relative PYTHONPATH (a
    # source-tree run, PYTHONPATH=python) is made absolute so it still points at the sources.
    env = dict(os.environ)
    if env.get("PYTHONPATH"):
        env["PYTHONPATH"] = os.pathsep.join(
            os.path.abspath(p) for p in env["PYTHONPATH"].split(os.pathsep) if p
        )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd="/", env=env)
    version, core_loaded, init_file = out.stdout.split()
    assert version == cargo_workspace_version()
    try:
        dist = metadata.distribution("dags-slam")
        installed_here = (Path(str(dist.locate_file("dags_slam/__init__.py"))).resolve()
                          == Path(init_file).resolve())
    except metadata.PackageNotFoundError:
        installed_here = False
    assert core_loaded == ("False" if installed_here else "True")
