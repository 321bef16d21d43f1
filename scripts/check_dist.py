"""Checks of the release artefacts: ``python scripts/check_dist.py WHEEL [--sdist SDIST]``.

The wheel:
- ``auditwheel show`` (printed whole): the platform tag it is consistent with must be a manylinux
  tag no newer than manylinux_2_28, and no external shared library may be required beyond the
  manylinux set (auditwheel lists any as "external shared libraries are required");
- its file name carries ``abi3`` and ``manylinux_2_28``; its METADATA version is the Cargo
  workspace version (the one place the version is set);
- the compiled core's ELF ``NEEDED`` entries are printed and must not name the Vulkan loader
  (wgpu opens ``libvulkan.so.1`` at run time, so the wheel imports and runs CPU-only without it);
- its files: printed with sizes; only the package's Python sources, stubs, YAML configs, the one
  compiled core and the dist-info are allowed (no ``../shared`` data, no models, no images).
The sdist: printed size; no file from ``../shared``, no model, image, sequence or binary file.
Exit 1 with one line per problem.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tarfile
import tempfile
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
NEWEST_GLIBC_MINOR = 28  # manylinux_2_28: glibc 2.28 (AlmaLinux 8, Debian 10, Ubuntu 18.10+)

# Anything that is data, a model or a build product, never source.
FORBIDDEN_SUFFIXES = {
    ".onnx", ".pt", ".pth", ".safetensors", ".bin", ".npz", ".npy", ".png", ".jpg", ".jpeg",
    ".ply", ".rrd", ".session", ".zip", ".tgz", ".gz", ".bag", ".h5", ".pkl", ".so", ".pyc",
}
FORBIDDEN_PARTS = {"shared", "tum_gt", "__pycache__", "target", "dist", ".git"}
WHEEL_ALLOWED_SUFFIXES = {".py", ".pyi", ".typed", ".yaml", ".md"}


def cargo_version() -> str:
    text = (REPO / "Cargo.toml").read_text()
    match = re.search(r"^\[workspace\.package\][^\[]*?^version\s*=\s*\"([^\"]+)\"", text,
                      re.MULTILINE | re.DOTALL)
    if not match:
        sys.exit("check_dist: no version in Cargo.toml [workspace.package]")
    return match.group(1)


def human(size: int) -> str:
    return f"{size} bytes ({size / 2**20:.2f} MiB)"


def check_auditwheel(wheel: Path, problems: list[str]) -> None:
    out = subprocess.run([sys.executable, "-m", "auditwheel", "show", str(wheel)],
                         capture_output=True, text=True)
    print("--- auditwheel show " + wheel.name)
    print((out.stdout + out.stderr).rstrip())
    print("---")
    if out.returncode != 0:
        problems.append(f"auditwheel show exited {out.returncode}")
        return
    text = " ".join(out.stdout.split())
    tag = re.search(r'consistent with the following platform tag: "([^"]+)"', text)
    if not tag:
        problems.append("auditwheel show names no platform tag")
    else:
        glibc = re.fullmatch(r"manylinux_2_(\d+)_x86_64", tag.group(1))
        legacy = tag.group(1) in {"manylinux1_x86_64", "manylinux2010_x86_64",
                                  "manylinux2014_x86_64"}
        if not (legacy or (glibc and int(glibc.group(1)) <= NEWEST_GLIBC_MINOR)):
            problems.append(f"platform tag {tag.group(1)} is not manylinux_2_28 or older")
    if "external shared libraries are required" in text:
        problems.append("the wheel needs external shared libraries (see auditwheel show above)")


def check_needed(so_bytes: bytes, problems: list[str]) -> None:
    with tempfile.NamedTemporaryFile(suffix=".so") as tmp:
        tmp.write(so_bytes)
        tmp.flush()
        try:
            out = subprocess.run(["readelf", "-d", tmp.name], capture_output=True, text=True,
                                 check=True).stdout
        except (OSError, subprocess.CalledProcessError) as err:
            problems.append(f"readelf failed ({err}): the core's NEEDED entries are unchecked "
                            "(install binutils)")
            return
    needed = re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", out)
    print("_core NEEDED: " + ", ".join(needed))
    if any("vulkan" in lib for lib in needed):
        problems.append("the core links the Vulkan loader (it must be opened at run time)")


def check_optional_torch(meta: str, problems: list[str]) -> None:
    """torch (several GB from PyPI) may only come with the ``torch`` extra."""
    torch_lines = re.findall(r"^Requires-Dist: torch\b.*$", meta, re.MULTILINE)
    if not torch_lines:
        problems.append("METADATA lists no torch extra (pip install dags-slam[torch])")
    for line in torch_lines:
        if "extra == 'torch'" not in line and 'extra == "torch"' not in line:
            problems.append(f"torch is not confined to the torch extra: {line}")


def forbidden(path: str) -> bool:
    parts = Path(path).parts
    return (Path(path).suffix.lower() in FORBIDDEN_SUFFIXES
            or any(part in FORBIDDEN_PARTS for part in parts))


def check_wheel(wheel: Path, problems: list[str]) -> None:
    version = cargo_version()
    name = wheel.name
    if "-abi3-" not in name or "manylinux_2_28_x86_64" not in name:
        problems.append(f"{name}: expected an abi3 manylinux_2_28_x86_64 wheel")
    if f"dags_slam-{version}-" not in name:
        problems.append(f"{name}: file name version is not the Cargo version {version}")
    check_auditwheel(wheel, problems)
    with zipfile.ZipFile(wheel) as zf:
        infos = zf.infolist()
        print(f"wheel {name}: {human(wheel.stat().st_size)}, {len(infos)} files, "
              f"{human(sum(i.file_size for i in infos))} unpacked")
        for info in sorted(infos, key=lambda i: i.filename):
            print(f"  {info.file_size:>10}  {info.filename}")
        cores = [i.filename for i in infos if i.filename.endswith(".so")]
        if cores != ["dags_slam/_core.abi3.so"]:
            problems.append(f"expected exactly one compiled core dags_slam/_core.abi3.so: {cores}")
        else:
            check_needed(zf.read(cores[0]), problems)
        metadata = next((i.filename for i in infos if i.filename.endswith(".dist-info/METADATA")),
                        None)
        if metadata is None:
            problems.append("no METADATA in the wheel")
        else:
            meta = zf.read(metadata).decode()
            found = re.search(r"^Version: (\S+)$", meta, re.MULTILINE)
            if not found or found.group(1) != version:
                problems.append(f"METADATA version {found and found.group(1)} != Cargo {version}")
            check_optional_torch(meta, problems)
        for info in infos:
            path = info.filename
            if path.endswith("/") or ".dist-info/" in path or path == "dags_slam/_core.abi3.so":
                continue
            if (not path.startswith("dags_slam/")
                    or Path(path).suffix not in WHEEL_ALLOWED_SUFFIXES or forbidden(path)):
                problems.append(f"wheel holds an unexpected file: {path}")


def check_sdist(sdist: Path, problems: list[str]) -> None:
    with tarfile.open(sdist) as tf:
        members = [m for m in tf.getmembers() if m.isfile()]
    print(f"sdist {sdist.name}: {human(sdist.stat().st_size)}, {len(members)} files, "
          f"{human(sum(m.size for m in members))} unpacked")
    for member in members:
        inner = member.name.split("/", 1)[-1]  # without the dags_slam-<version>/ prefix
        if forbidden(inner):
            problems.append(f"sdist holds a data, model or build file: {inner}")
        if member.size > 2 * 2**20:
            problems.append(f"sdist holds a file over 2 MiB: {inner} ({member.size} bytes)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("wheel", type=Path)
    parser.add_argument("--sdist", type=Path)
    args = parser.parse_args()
    problems: list[str] = []
    check_wheel(args.wheel, problems)
    if args.sdist:
        check_sdist(args.sdist, problems)
    for problem in problems:
        print(f"check_dist: {problem}", file=sys.stderr)
    if not problems:
        print("check_dist: ok")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
