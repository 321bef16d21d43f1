"""dags_slam.io: the Gaussian map PLY (INRIA 3DGS layout + motion_prob) and x y z clouds through
the compiled core, checked against the independent ``plyfile`` reader and writer."""

from __future__ import annotations

import numpy as np
import pytest
from plyfile import PlyData, PlyElement

import dags_slam._core  # noqa: F401  (a missing compiled core must fail, not skip)
from dags_slam import io as ply_io
from dags_slam import raster

KEYS = ("means", "log_scales", "quats", "opacity_logits", "sh", "motion_prob")


def inria_names(k: int) -> list[str]:
    return (
        ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
        + [f"f_rest_{j}" for j in range(3 * (k - 1))]
        + ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    )


def gaussians(n: int, degree: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Renderable Gaussians in front of the identity camera, float32, with awkward values
    (negative zero, subnormals) in the colour coefficients."""
    rng = np.random.default_rng(seed)
    k = (degree + 1) ** 2
    sh = rng.normal(0, 0.5, (n, k, 3)).astype(np.float32)
    sh.flat[::7] = -0.0
    sh.flat[3::11] = np.float32(1e-45)
    return {
        "means": np.column_stack(
            [rng.uniform(-0.5, 0.5, n), rng.uniform(-0.4, 0.4, n), rng.uniform(1.5, 3.0, n)]
        ).astype(np.float32),
        "log_scales": rng.uniform(-3.5, -2.0, (n, 3)).astype(np.float32),
        "quats": rng.normal(size=(n, 4)).astype(np.float32),
        "opacity_logits": rng.normal(0, 2, n).astype(np.float32),
        "sh": sh,
        "motion_prob": rng.uniform(0, 1, n).astype(np.float32),
    }


def assert_equal_maps(a, b):
    assert set(b) == set(KEYS)
    for key in KEYS:
        assert b[key].dtype == np.float32, key
        assert b[key].shape == a[key].shape, key
        assert np.array_equal(a[key], b[key]), key
        # bit-identical, negative zeros included
        assert np.array_equal(a[key].view(np.uint32), b[key].view(np.uint32)), key


@pytest.mark.parametrize("degree", [0, 3])
@pytest.mark.parametrize("encoding", ply_io.ENCODINGS)
def test_round_trip_is_exact(tmp_path, degree, encoding):
    g = gaussians(57, degree)
    path = tmp_path / "map.ply"
    ply_io.write_ply(path, g, encoding=encoding)
    assert_equal_maps(g, ply_io.read_ply(path))
    assert_equal_maps(g, ply_io.read_ply(str(path)))


@pytest.mark.parametrize("degree", [0, 1, 3])
def test_plyfile_reads_our_file_in_the_inria_layout(tmp_path, degree):
    g = gaussians(9, degree, seed=degree)
    k = (degree + 1) ** 2
    path = tmp_path / "map.ply"
    ply_io.write_ply(path, g)
    ply = PlyData.read(str(path))
    assert not ply.text and ply.byte_order == "<"
    assert [e.name for e in ply.elements] == ["vertex"]
    vertex = ply["vertex"]
    assert vertex.count == 9
    names = inria_names(k) + ["motion_prob"]
    assert [p.name for p in vertex.properties] == names
    assert all(vertex.data.dtype[name] == np.dtype("<f4") for name in names)
    v = vertex.data
    assert np.array_equal(np.column_stack([v["x"], v["y"], v["z"]]), g["means"])
    assert not np.any(np.column_stack([v["nx"], v["ny"], v["nz"]]))
    assert np.array_equal(np.column_stack([v[f"f_dc_{c}"] for c in range(3)]), g["sh"][:, 0])
    for c in range(3):
        for kk in range(1, k):
            assert np.array_equal(v[f"f_rest_{c * (k - 1) + kk - 1}"], g["sh"][:, kk, c])
    assert np.array_equal(v["opacity"], g["opacity_logits"])
    assert np.array_equal(np.column_stack([v[f"scale_{i}"] for i in range(3)]), g["log_scales"])
    assert np.array_equal(np.column_stack([v[f"rot_{i}"] for i in range(4)]), g["quats"])
    assert np.array_equal(v["motion_prob"], g["motion_prob"])


def plyfile_inria(path, g, text: bool, dtype: str = "f4", motion: bool = False, order="<"):
    """Write ``g`` in the INRIA layout with plyfile (the way 3DGS tools do)."""
    n, k, _ = g["sh"].shape
    names = inria_names(k) + (["motion_prob"] if motion else [])
    columns = [
        g["means"],
        np.zeros((n, 3)),
        g["sh"][:, 0],
        g["sh"][:, 1:].transpose(0, 2, 1).reshape(n, -1),  # channel-major f_rest
        g["opacity_logits"][:, None],
        g["log_scales"],
        g["quats"],
    ] + ([g["motion_prob"][:, None]] if motion else [])
    flat = np.concatenate([np.asarray(c, dtype=np.float64) for c in columns], axis=1)
    data = np.empty(n, dtype=[(name, dtype) for name in names])
    for j, name in enumerate(names):
        data[name] = flat[:, j]
    PlyData([PlyElement.describe(data, "vertex")], text=text, byte_order=order).write(str(path))


@pytest.mark.parametrize("text", [False, True], ids=["binary", "ascii"])
@pytest.mark.parametrize("degree", [0, 2])
def test_we_read_inria_files_written_by_plyfile(tmp_path, text, degree):
    g = gaussians(13, degree, seed=4)
    path = tmp_path / "inria.ply"
    plyfile_inria(path, g, text=text)
    back = ply_io.read_ply(path)
    expected = dict(g, motion_prob=np.zeros(13, np.float32))  # absent: M = 0
    assert_equal_maps(expected, back)

    plyfile_inria(path, g, text=text, motion=True)
    assert_equal_maps(g, ply_io.read_ply(path))


def test_we_read_double_and_big_endian_plyfile_files(tmp_path):
    g = gaussians(6, 1, seed=5)
    path = tmp_path / "double.ply"
    plyfile_inria(path, g, text=False, dtype="f8", motion=True, order=">")
    assert PlyData.read(str(path)).byte_order == ">"
    assert_equal_maps(g, ply_io.read_ply(path))  # float32 values survive a double file


def test_bad_files_raise_errors_naming_the_file(tmp_path):
    path = tmp_path / "map.ply"
    ply_io.write_ply(path, gaussians(20, 1))
    data = path.read_bytes()

    path.write_bytes(data[:-10])
    with pytest.raises(ValueError, match="truncated") as err:
        ply_io.read_ply(path)
    assert str(path) in str(err.value)

    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    with pytest.raises(ValueError, match="not a PLY file") as err:
        ply_io.read_ply(junk)
    assert str(junk) in str(err.value)

    header = data[: data.index(b"end_header\n")].decode()
    bad = tmp_path / "bad.ply"
    bad.write_bytes(header.replace("property float opacity\n", "").encode() + b"end_header\n")
    with pytest.raises(ValueError, match="missing vertex property 'opacity'") as err:
        ply_io.read_ply(bad)
    assert str(bad) in str(err.value)

    no_rest = header.replace("property float f_rest_8\n", "") + "end_header\n"
    bad.write_bytes(no_rest.encode())
    with pytest.raises(ValueError, match="8 f_rest_"):
        ply_io.read_ply(bad)

    with pytest.raises(FileNotFoundError, match="file not found") as err:
        ply_io.read_ply(tmp_path / "none.ply")
    assert "none.ply" in str(err.value)
    with pytest.raises(OSError):
        ply_io.write_ply(tmp_path / "no" / "dir.ply", gaussians(2, 0))


def test_writer_refuses_what_the_reader_would(tmp_path):
    g = gaussians(5, 0)
    path = tmp_path / "never.ply"
    g["means"][3, 1] = np.nan
    with pytest.raises(ValueError, match="gaussians.means: non-finite value at index 3"):
        ply_io.write_ply(path, g)
    g = gaussians(5, 0)
    g["motion_prob"][1] = 1.5
    with pytest.raises(ValueError, match=r"motion_prob\[1\] = 1.5"):
        ply_io.write_ply(path, g)
    with pytest.raises(ValueError, match="encoding"):
        ply_io.write_ply(path, gaussians(5, 0), encoding="binary")
    with pytest.raises(ValueError, match="missing keys"):
        ply_io.write_ply(path, {"means": np.zeros((1, 3))})
    assert not path.exists()

    # motion_prob optional: written as zeros; float64 input converted
    g = {k: v.astype(np.float64) for k, v in gaussians(5, 0).items() if k != "motion_prob"}
    ply_io.write_ply(path, g)
    back = ply_io.read_ply(path)
    assert np.array_equal(back["motion_prob"], np.zeros(5, np.float32))
    assert np.array_equal(back["means"], g["means"].astype(np.float32))


def test_read_ply_output_renders(tmp_path):
    g = gaussians(40, 1, seed=7)
    path = tmp_path / "map.ply"
    ply_io.write_ply(path, g)
    camera = {
        "fx": 30.0, "fy": 30.0, "cx": 11.5, "cy": 8.5, "width": 24, "height": 18,
        "world_from_camera": np.eye(4),
    }  # fmt: skip
    out = raster.render(ply_io.read_ply(path), camera, backend="cpu")
    expected = raster.render(g, camera, backend="cpu")
    assert out["color"].shape == (18, 24, 3)
    assert out["alpha"].max() > 0.05
    for key in ("color", "depth", "alpha", "static_weight"):
        assert np.array_equal(out[key], expected[key]), key


def test_point_clouds(tmp_path):
    rng = np.random.default_rng(2)
    points = rng.normal(size=(100, 3)).astype(np.float32)
    for encoding in ply_io.ENCODINGS:
        path = tmp_path / f"{encoding}.ply"
        ply_io.write_point_cloud(path, points, encoding=encoding)
        back = ply_io.read_point_cloud(path)
        assert back.dtype == np.float32 and np.array_equal(back, points)
        v = PlyData.read(str(path))["vertex"]
        assert [p.name for p in v.properties] == ["x", "y", "z"]
        assert np.array_equal(np.column_stack([v["x"], v["y"], v["z"]]), points)

    # written by plyfile with extra properties and a face element
    data = np.zeros(3, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("red", "u1")])
    data["x"], data["z"], data["red"] = [1, 2, 3], [-1, -2, -3], 200
    faces = np.array([([0, 1, 2],)], dtype=[("vertex_indices", "i4", (3,))])
    path = tmp_path / "mesh.ply"
    PlyData([PlyElement.describe(data, "vertex"), PlyElement.describe(faces, "face")]).write(
        str(path)
    )
    assert ply_io.read_point_cloud(path).tolist() == [[1, 0, -1], [2, 0, -2], [3, 0, -3]]

    with pytest.raises(ValueError, match="points must have shape"):
        ply_io.write_point_cloud(path, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        ply_io.write_point_cloud(path, np.full((2, 3), np.inf))


def test_corrupted_files_raise_value_errors_never_crash(tmp_path):
    """Random truncations, byte flips and header edits of valid files (binary and ascii): each
    read returns a map or raises ValueError naming the file (a Rust panic would surface as
    pyo3's PanicException, a BaseException, and fail the test)."""
    rng = np.random.default_rng(11)
    path = tmp_path / "fuzz.ply"
    originals = []
    for encoding in ("binary_little_endian", "ascii"):
        ply_io.write_ply(path, gaussians(6, 1), encoding=encoding)
        originals.append(path.read_bytes())
    for trial in range(300):
        data = bytearray(originals[trial % 2])
        action = trial % 3
        if action == 0:
            data = data[: rng.integers(0, len(data))]
        elif action == 1:
            for at in rng.integers(0, len(data), rng.integers(1, 8)):
                data[at] = rng.integers(0, 256)
        else:
            end = data.index(b"end_header")
            at = rng.integers(0, end)
            data[at:at] = rng.choice([b"\n", b" ", b"x", b"-1", b"9" * 25, b"\x00"])
        path.write_bytes(bytes(data))
        try:
            ply_io.read_ply(path)
        except ValueError as err:
            assert str(path) in str(err)

    for count in ("999999999999", "99999999999999999999999999", "-3"):
        text = originals[0].replace(b"element vertex 6", f"element vertex {count}".encode())
        path.write_bytes(text)
        with pytest.raises(ValueError, match=str(path)):
            ply_io.read_ply(path)
