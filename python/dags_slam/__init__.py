"""dags-slam: dynamic-aware 3D Gaussian Splatting SLAM for RGB-D cameras.

The engine is Rust (``dags_slam._core``); this package adds dataset IO, instance segmentation,
evaluation, the synthetic benchmark and the ``dags-slam`` command line. Pure-Python modules do not
import the compiled core, so dataset and evaluation tools work on their own (``System`` imports
it when it starts).
"""

from dags_slam.system import SlamConfig, SlamRun, System


def _find_version() -> str:
    """The package version, from one place: the Cargo workspace version (``Cargo.toml``).

    maturin writes it into the wheel's metadata and the compiled core carries it as
    ``_core.__version__`` (``env!("CARGO_PKG_VERSION")``). The installed metadata is used only when
    it describes these very files (an installed wheel): a source tree run with
    ``PYTHONPATH=python`` may sit beside an older install whose metadata names another version,
    so there the version comes from the compiled core next to these sources. Importing the core
    is left to that fallback, so installed ``import dags_slam`` never loads it (the pure-Python
    tools work without it, see the module docstring).
    """
    from importlib import metadata
    from pathlib import Path

    try:
        dist = metadata.distribution("dags-slam")
        owner = Path(str(dist.locate_file("dags_slam/__init__.py"))).resolve()
        if owner == Path(__file__).resolve():
            return dist.version
    except (metadata.PackageNotFoundError, OSError):
        pass
    try:
        from dags_slam import _core
    except ImportError:  # a source tree without a built core: no trustworthy version
        return "0+unknown"
    return str(_core.__version__)


def __getattr__(name: str):
    # Looked up on first use (PEP 562), so ``import dags_slam`` stays cheap.
    if name == "__version__":
        version = _find_version()
        globals()["__version__"] = version
        return version
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["__version__", "SlamConfig", "SlamRun", "System"]
