"""``x y z`` float32 point clouds in PLY (SPEC: ``static_cloud.ply``), ASCII or binary.

Written by hand because only this tiny subset is needed (vertex element with float x, y, z,
optionally followed by other scalar properties, which are skipped on reading) and the maintained
PLY libraries (plyfile, open3d) are not dependencies of the package. The map PLY of 3DGS is
handled by the Rust core.
"""

from __future__ import annotations

from pathlib import Path
from typing import List, Tuple, Union

import numpy as np

from dags_slam.errors import DatasetError

PathLike = Union[str, Path]

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


def write_point_cloud(path: PathLike, points: np.ndarray, binary: bool = True) -> None:
    """Write (N, 3) points as a PLY with float32 ``x y z`` (binary little endian or ASCII)."""
    pts = np.asarray(points, dtype=np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    fmt = "binary_little_endian" if binary else "ascii"
    header = (
        f"ply\nformat {fmt} 1.0\nelement vertex {pts.shape[0]}\n"
        "property float x\nproperty float y\nproperty float z\nend_header\n"
    )
    with Path(path).open("wb") as out:
        out.write(header.encode("ascii"))
        if binary:
            out.write(pts.astype("<f4").tobytes())
        else:
            for x, y, z in pts:
                out.write(f"{float(x)!r} {float(y)!r} {float(z)!r}\n".encode("ascii"))


def _parse_header(path: Path, data: bytes) -> Tuple[str, int, List[Tuple[str, str]], int]:
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise DatasetError(f"{path}: not a PLY file (no 'ply' magic / 'end_header')")
    newline = data.find(b"\n", end)
    body_start = len(data) if newline < 0 else newline + 1
    lines = data[:end].decode("ascii", errors="replace").splitlines()
    fmt = ""
    count = -1
    props: List[Tuple[str, str]] = []
    current = None
    for number, line in enumerate(lines, start=1):
        words = line.split()
        if not words or words[0] in ("ply", "comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3:
            if count >= 0:
                break  # elements after the vertices do not change where the vertices are
            current = words[1]
            try:
                size = int(words[2])
            except ValueError:
                raise DatasetError(f"{path}:{number}: bad element count {words[2]!r}") from None
            if current == "vertex":
                count = size
            elif size != 0:
                raise DatasetError(f"{path}:{number}: element {current!r} before 'vertex'")
        elif words[0] == "property" and current == "vertex":
            if len(words) != 3 or words[1] not in _PLY_TYPES:
                raise DatasetError(f"{path}:{number}: unsupported vertex property {line!r}")
            props.append((words[2], _PLY_TYPES[words[1]]))
        elif words[0] == "property":
            continue
        else:
            raise DatasetError(f"{path}:{number}: unexpected header line {line!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise DatasetError(f"{path}: unsupported PLY format {fmt!r}")
    names = [name for name, _ in props]
    if count < 0 or names[:3] != ["x", "y", "z"]:
        raise DatasetError(f"{path}: expected a vertex element starting with x y z properties")
    return fmt, count, props, body_start


def read_point_cloud(path: PathLike) -> np.ndarray:
    """Read the vertex positions of a PLY file as (N, 3) float64."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: point cloud file not found")
    data = path.read_bytes()
    fmt, count, props, body_start = _parse_header(path, data)
    body = data[body_start:]
    if fmt == "ascii":
        rows = body.decode("ascii", errors="replace").split("\n")
        rows = [r for r in rows if r.strip()]
        if len(rows) < count:
            raise DatasetError(f"{path}: header declares {count} vertices, file has {len(rows)}")
        try:
            values = np.array([r.split()[:3] for r in rows[:count]], dtype=np.float64)
        except ValueError as err:
            raise DatasetError(f"{path}: malformed vertex line ({err})") from err
        points = values.reshape(count, 3)
    else:
        endian = "<" if fmt == "binary_little_endian" else ">"
        dtype = np.dtype([(name, endian + kind) for name, kind in props])
        if len(body) < count * dtype.itemsize:
            raise DatasetError(
                f"{path}: header declares {count} vertices but the data is truncated"
            )
        vertices = np.frombuffer(body, dtype=dtype, count=count)
        points = np.stack([vertices["x"], vertices["y"], vertices["z"]], axis=1)
        points = points.astype(np.float64)
    if not np.all(np.isfinite(points)):
        raise DatasetError(f"{path}: point cloud contains NaN or infinite coordinates")
    return points
