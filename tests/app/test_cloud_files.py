"""The strict .ply / .pcd reader: open3d round trips, and every corrupt file is one clear DatasetError."""

import struct
import time
import tracemalloc

import numpy as np
import pytest

from app.clouds import cloud_files, pcd_files
from app.clouds.cloud_files import read_cloud_bytes, read_cloud_file
from app.clouds.scene_sources import CloudFolderSource
from model.errors import DatasetError


def _xyz(n=300, seed=0):
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(-0.3, 0.3, n), rng.uniform(-0.2, 0.2, n), rng.uniform(0.5, 1.0, n)], 1)


def _o3d_file(tmp_path, suffix, colors=True, normals=False, n=300, **kwargs):
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(_xyz(n)))
    rng = np.random.default_rng(1)
    if colors:
        pcd.colors = o3d.utility.Vector3dVector(rng.uniform(0, 1, (n, 3)))
    if normals:
        pcd.normals = o3d.utility.Vector3dVector(rng.uniform(-1, 1, (n, 3)))
    path = tmp_path / f"cloud{suffix}"
    assert o3d.io.write_point_cloud(str(path), pcd, **kwargs)
    return path


def _open3d_reads(path):
    import open3d as o3d

    pcd = o3d.io.read_point_cloud(str(path))
    return np.asarray(pcd.points), (np.asarray(pcd.colors) if pcd.has_colors() else None)


def _ply(points, fmt="binary_little_endian", props=("float x", "float y", "float z"), extra=b"", count=None, rows=None):
    """A hand-made PLY: ``points`` rows packed with the property types (or ascii rows), then ``extra``."""
    head = [b"ply", f"format {fmt} 1.0".encode(), b"comment hand made",
            f"element vertex {len(points) if count is None else count}".encode()]
    head += [f"property {p}".encode() for p in props]
    head += [b"end_header", b""]
    codes = {"float": "f", "double": "d", "uchar": "B", "int": "i", "short": "h"}
    if fmt == "ascii":
        body = rows if rows is not None else b"".join((" ".join(repr(float(v)) for v in row) + "\n").encode() for row in points)
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        fmt_row = order + "".join(codes[p.split()[0]] for p in props)
        body = b"".join(struct.pack(fmt_row, *[int(v) if codes[p.split()[0]] in "Bih" else v for v, p in zip(row, props)])
                        for row in points)
    return b"\n".join(head) + body + extra


def _pcd(points, data="ascii", fields="x y z", size="4 4 4", types="F F F", width=None, height=1, body=None):
    width = len(points) // height if width is None else width
    head = (f"# .PCD v0.7\nVERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {types}\nCOUNT {' '.join('1' for _ in fields.split())}\n"
            f"WIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {width * height}\nDATA {data}\n").encode()
    if body is None:
        if data == "ascii":
            body = b"".join((" ".join(repr(float(v)) for v in row) + "\n").encode() for row in points)
        else:
            body = np.asarray(points, "<f4").tobytes()
    return head + body


def _raises(data, name, match):
    with pytest.raises(DatasetError, match=match) as info:
        read_cloud_bytes(data, name)
    text = str(info.value)
    assert "\n" not in text and text.startswith(f"{name}: "), text
    return text


# --- round trips ----------------------------------------------------------------------------


@pytest.mark.parametrize("suffix,kwargs", [
    (".ply", {"write_ascii": True}), (".ply", {"write_ascii": False}),
    (".pcd", {"write_ascii": True}), (".pcd", {"write_ascii": False}), (".pcd", {"compressed": True}),
])
@pytest.mark.parametrize("colors", [True, False])
def test_open3d_files_read_as_open3d_reads_them(tmp_path, suffix, kwargs, colors):
    path = _o3d_file(tmp_path, suffix, colors=colors, normals=True, n=2000, **kwargs)
    cloud = read_cloud_file(path)
    xyz, rgb = _open3d_reads(path)
    assert cloud.dtype == np.float64 and cloud.shape == (2000, 6 if colors else 3)
    np.testing.assert_allclose(cloud[:, :3], xyz, rtol=1e-12, atol=0)
    if colors:
        assert cloud[:, 3:].max() > 1 and (cloud[:, 3:] == np.round(cloud[:, 3:])).all()  # 0..255 as stored
        np.testing.assert_allclose(cloud[:, 3:] / 255.0, rgb, atol=1e-12)


def test_compressed_pcd_with_long_repeats_and_the_lzf_decoder(tmp_path):
    import open3d as o3d

    grid = np.stack(np.meshgrid(np.arange(40) * 0.01, np.arange(30) * 0.01, [0.8]), -1).reshape(-1, 3)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(grid))
    pcd.colors = o3d.utility.Vector3dVector(np.tile([[1.0, 0.5, 0.0]], (len(grid), 1)))
    path = tmp_path / "grid.pcd"
    assert o3d.io.write_point_cloud(str(path), pcd, compressed=True)
    assert path.stat().st_size < len(grid) * 16 / 4  # the constant z and colour compress: back references are used
    xyz, rgb = _open3d_reads(path)
    cloud = read_cloud_file(path)
    np.testing.assert_allclose(cloud[:, :3], xyz, rtol=1e-12, atol=0)
    np.testing.assert_allclose(cloud[:, 3:] / 255.0, rgb, atol=1e-12)
    # a literal run, then a 7-byte back reference 3 bytes back (it overlaps what it writes), then a long one
    stream = bytes([2]) + b"abc" + bytes([5 << 5, 2]) + bytes([7 << 5, 3, 0])
    assert pcd_files._lzf_decompress(stream, 22, "s.pcd") == b"abcabcabca" + b"a" * 12
    with pytest.raises(DatasetError, match="unpacks to 22 bytes, 23 declared"):
        pcd_files._lzf_decompress(stream, 23, "s.pcd")


def test_a_mesh_ply_skips_its_faces(tmp_path):
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh.create_box(0.1, 0.2, 0.3)
    mesh.translate((0, 0, 0.5))
    for ascii_ in (True, False):
        path = tmp_path / f"box{int(ascii_)}.ply"
        assert o3d.io.write_triangle_mesh(str(path), mesh, write_ascii=ascii_)
        np.testing.assert_allclose(read_cloud_file(path), np.asarray(mesh.vertices))


def test_faces_of_mixed_sizes_and_big_endian_and_extra_properties():
    xyz = _xyz(4)
    props = ("float x", "float y", "float z", "float nx", "uchar red", "uchar green", "uchar blue", "uchar alpha")
    rows = [list(p) + [0.5, 10 * i, 20, 30, 255] for i, p in enumerate(xyz)]
    faces = struct.pack(">B3i", 3, 0, 1, 2) + struct.pack(">B4i", 4, 0, 1, 2, 3)
    data = _ply(rows, "binary_big_endian", props)
    data = data.replace(b"end_header", b"element face 2\nproperty list uchar int vertex_indices\nend_header") + faces
    cloud = read_cloud_bytes(data, "mixed.ply")
    np.testing.assert_allclose(cloud[:, :3], xyz.astype(np.float32))
    np.testing.assert_array_equal(cloud[:, 3:], [[10 * i, 20, 30] for i in range(4)])
    _raises(data[:-3], "mixed.ply", r"truncated: the data ends inside the 2 'face' rows")


def test_float_colours_and_an_element_before_the_vertices():
    data = (b"ply\nformat ascii 1.0\nelement camera 1\nproperty float fov\nelement vertex 2\nproperty double x\n"
            b"property double y\nproperty double z\nproperty float red\nproperty float green\nproperty float blue\nend_header\n"
            b"1.2\n0 0 1 0.5 0.25 1\n0.1 0.2 0.3 0 0 0\n\n")
    np.testing.assert_array_equal(read_cloud_bytes(data, "c.ply"), [[0, 0, 1, 0.5, 0.25, 1], [0.1, 0.2, 0.3, 0, 0, 0]])


def test_pcd_padding_wide_fields_separate_rgb_and_pcl_ascii_rgb():
    head = (b"VERSION .7\nFIELDS x y z _ hist r g b\nSIZE 4 4 4 4 4 1 1 1\nTYPE F F F F F U U U\nCOUNT 1 1 1 1 3 1 1 1\n"
            b"WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n")
    body = b"0.1 0.2 0.9 0 1 2 3 255 0 7\n0.2 0.3 0.8 0 4 5 6 1 2 3\n"
    np.testing.assert_allclose(read_cloud_bytes(head + body, "w.pcd"), [[0.1, 0.2, 0.9, 255, 0, 7], [0.2, 0.3, 0.8, 1, 2, 3]])
    record = struct.pack("<4f3f3B", 0.1, 0.2, 0.9, 0, 1, 2, 3, 255, 0, 7)
    binary = head.replace(b"ascii", b"binary") + record * 2
    np.testing.assert_allclose(read_cloud_bytes(binary, "w.pcd")[1], [0.1, 0.2, 0.9, 255, 0, 7], rtol=1e-6)
    # PCL writes a float rgb field as its uint32 value in ascii
    pcl = _pcd([], fields="x y z rgb", size="4 4 4 4", types="F F F F", width=1, body=b"0.1 0.2 0.9 16711935\n")
    np.testing.assert_allclose(read_cloud_bytes(pcl, "pcl.pcd"), [[0.1, 0.2, 0.9, 255, 0, 255]])


def test_organised_cloud_keeps_nan_rows_but_all_nan_is_refused():
    xyz = _xyz(12).astype(np.float32)
    xyz[[1, 5, 6]] = np.nan
    for data in ("ascii", "binary"):
        cloud = read_cloud_bytes(_pcd(xyz, data, width=4, height=3), "org.pcd")
        assert cloud.shape == (12, 3) and np.isnan(cloud[[1, 5, 6]]).all() and np.isfinite(np.delete(cloud, [1, 5, 6], 0)).all()
        _raises(_pcd(np.full((12, 3), np.nan), data, width=4, height=3), "org.pcd", "no finite point: all 12 points")


def test_small_trailing_bytes_are_tolerated_more_are_refused():
    data = _ply(_xyz(10))
    assert read_cloud_bytes(data + b"\r\n", "t.ply").shape == (10, 3)
    _raises(data + b"\0" * 12, "t.ply", "12 bytes follow the data the header declares")
    _raises(_pcd(_xyz(10), "binary") + b"\0" * 40, "t.pcd", "40 bytes follow")
    _raises(_ply(_xyz(10), "ascii") + b"1 2 3\n", "t.ply", "1 ascii rows follow the 10 the header declares")


def test_read_cloud_file_caps_and_empty(tmp_path, monkeypatch):
    (tmp_path / "e.ply").write_bytes(b"")
    with pytest.raises(DatasetError, match="e.ply: empty file"):
        read_cloud_file(tmp_path / "e.ply")
    (tmp_path / "big.pcd").write_bytes(_pcd(_xyz(10)))
    monkeypatch.setattr(cloud_files, "MAX_CLOUD_BYTES", 100)
    with pytest.raises(DatasetError, match=r"big.pcd: \d+ bytes is more than the 100"):
        read_cloud_file(tmp_path / "big.pcd")


def test_scene_sources_still_exports_the_cap():
    from app.clouds import scene_sources

    assert scene_sources.MAX_CLOUD_BYTES == cloud_files.MAX_CLOUD_BYTES == 512 * 1024 * 1024


# --- corrupt files --------------------------------------------------------------------------


@pytest.mark.parametrize("keep", [0.99, 0.5, 0.1, 0.001])
def test_truncated_binary_ply_is_refused_at_any_cut(tmp_path, keep):
    path = _o3d_file(tmp_path, ".ply", n=8192)  # double xyz + uchar rgb: 27-byte records
    data = path.read_bytes()
    start = data.index(b"end_header\n") + len(b"end_header\n")
    cut = start + int((len(data) - start) * keep)
    _raises(data[:cut], "cut.ply", rf"truncated: the header declares 8192 vertices of 27 bytes \(221184 bytes\) "
                                   rf"but the file holds {cut - start} bytes of data for them")


def test_truncated_or_compressed_cut_pcd_is_refused(tmp_path):
    data = _o3d_file(tmp_path, ".pcd", n=500, write_ascii=False).read_bytes()
    _raises(data[:-100], "cut.pcd", r"truncated: the header declares 500 points of 16 bytes \(8000 bytes\) but the file holds 7900")
    packed = _o3d_file(tmp_path, ".pcd", n=500, compressed=True).read_bytes()
    _raises(packed[:-50], "cut.pcd", "truncated: the compressed block is")
    start = packed.index(b"binary_compressed\n") + len(b"binary_compressed\n")
    _raises(packed[:start + 4], "cut.pcd", "needs an 8-byte size header")
    broken = bytearray(packed)
    broken[start + 8] = 0xFF  # a back reference as the first token: it points before the data
    _raises(bytes(broken), "cut.pcd", "corrupt binary_compressed data")
    ascii_ = _o3d_file(tmp_path, ".pcd", n=500, write_ascii=True).read_bytes()
    _raises(ascii_[:ascii_.rindex(b"\n", 0, len(ascii_) - 1) + 1], "cut.pcd", "declares 500 points but the file holds 499 ascii rows")


@pytest.mark.parametrize("name,data", [
    ("h.ply", _ply(_xyz(5))[:_ply(_xyz(5)).index(b"end_header") + 11]),
    ("h.ply", _ply(_xyz(5), "ascii")[:_ply(_xyz(5), "ascii").index(b"end_header") + 10]),
    ("h.pcd", _pcd(_xyz(5), "binary", body=b"")),
    ("h.pcd", _pcd(_xyz(5), "ascii", body=b"")),
])
def test_a_header_without_data_is_refused(name, data):
    _raises(data, name, r"no data: the header declares 5 (vertices|points) but nothing follows it")


def test_ascii_rows_missing_wrong_width_or_not_numbers():
    rows = _ply(_xyz(6), "ascii")
    _raises(rows[:rows.rindex(b"\n", 0, len(rows) - 1) + 1], "a.ply", "declares 6 vertices but the file holds 5 ascii rows")
    short = _ply(_xyz(3), "ascii", rows=b"0.1 0.2 0.9\n0.1 0.2\n0.3 0.1 0.8\n")
    _raises(short, "a.ply", "ascii row 2 of the vertices holds 2 values, the header declares 3")
    _raises(_ply(_xyz(2), "ascii", rows=b"0.1 0.2 0.9\n0.1 zz 0.5\n"), "a.ply", "ascii row 2 of the vertices: 'zz' is not a number")
    _raises(_pcd(_xyz(2), body=b"0.1 0.2 0.9 4\n0.1 0.2 0.5\n"), "a.pcd", "ascii row 1 of the points holds 4 values")


def test_garbage_bytes_are_refused():
    junk = np.random.default_rng(3).bytes(4096)
    _raises(junk, "g.ply", "not a PLY file")
    _raises(b"# comment\n" + junk, "g.pcd", r"not a PCD file|header never ends")
    head = _ply(_xyz(3), "ascii").split(b"end_header\n")[0] + b"end_header\n"
    _raises(head + b"\x89\xff\x00 1 2\n" * 3, "g.ply", "ascii row 1 of the vertices: .* is not a number")


def test_subnormal_garbage_and_absurd_coordinates():
    _raises(_ply(np.full((100, 3), 1e-320), props=("double x", "double y", "double z")), "s.ply",
            r"garbage coordinates: 300 of 300 values are nonzero but below 1e-30 in magnitude \(e.g. 1e-320\)")
    mostly_zero = np.zeros((100, 3))
    mostly_zero[:, 2] = 0.8
    assert read_cloud_bytes(_ply(mostly_zero, props=("double x", "double y", "double z")), "z.ply").shape == (100, 3)
    far = _xyz(50)
    far[7, 0] = 1e6
    _raises(_ply(far, "ascii"), "far.ply", r"absurd coordinates: a value of magnitude 1e\+06 is over 1000 m")
    _raises(_pcd(far, "binary"), "far.pcd", "absurd coordinates")


def test_a_declared_count_of_a_trillion_allocates_nothing():
    for fmt, pattern in (("binary_little_endian", r"truncated: the header declares 1000000000000 vertices of 12 bytes"),
                         ("ascii", "declares 1000000000000 vertices but the file holds 5 ascii rows")):
        data = _ply(_xyz(5), fmt, count=10**12)
        tracemalloc.start()
        began = time.perf_counter()
        _raises(data, "huge.ply", pattern)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert peak < 1_000_000 and time.perf_counter() - began < 1.0
    pcd = _pcd(_xyz(5), "binary", width=10**6, height=10**6)
    _raises(pcd, "huge.pcd", r"truncated: the header declares 1000000000000 points of 12 bytes")


@pytest.mark.parametrize("name,data,match", [
    ("f.ply", _ply(_xyz(3), "binary_middle_endian"), "unknown PLY format 'binary_middle_endian'"),
    ("f.ply", _ply(_xyz(3)).replace(b" 1.0", b" 2.0", 1), "unsupported PLY version '2.0'"),
    ("f.ply", _ply(_xyz(3)).replace(b"float z", b"quad z"), "unknown PLY property type"),
    ("f.ply", _ply(_xyz(3), props=("float x", "float y")), "no scalar x, y and z"),
    ("f.ply", _ply(_xyz(3)).replace(b"comment", b"bogus"), "header line 3 is not a PLY header line"),
    ("f.ply", _ply(_xyz(3)).replace(b"end_header\n", b""), "header never ends"),
    ("f.ply", _ply(_xyz(3), count=0), "declares 0 vertices"),
    ("f.pcd", _pcd(_xyz(3), "binary_zipped"), "unknown PCD DATA 'binary_zipped'"),
    ("f.pcd", _pcd(_xyz(3), types="F F Q"), "unsupported TYPE/SIZE"),
    ("f.pcd", _pcd(_xyz(3)).replace(b"POINTS 3", b"POINTS 4"), "POINTS '4' is not WIDTH x HEIGHT"),
    ("f.pcd", _pcd(_xyz(3), fields="x y w"), "no x, y and z fields"),
    ("f.xyz", b"0 0 1\n", "unknown point-cloud format '.xyz'"),
])
def test_unknown_or_malformed_headers(name, data, match):
    _raises(data, name, match)


def test_a_truncated_ply_in_a_cloud_folder_is_a_dataset_error(tmp_path):
    path = _o3d_file(tmp_path, ".ply", n=9000)
    path.write_bytes(path.read_bytes()[:4096])
    with pytest.raises(DatasetError, match=r"cloud.ply: truncated: the header declares 9000 vertices"):
        CloudFolderSource(tmp_path).load("cloud")
    with pytest.raises(DatasetError, match=r"cloud.ply: truncated"):
        CloudFolderSource(tmp_path).file_points("cloud")


def test_the_api_answers_a_truncated_cloud_with_a_422_naming_the_file(tmp_path):
    """What the issue saw: a cut .ply served as a normal scene, with HTTP 200 and grasps. Now a 422, before any model runs."""
    from fastapi.testclient import TestClient

    from app.api.service import ServiceState, create_app
    from app.clouds.scene_sources import open_source

    pts = np.random.default_rng(0).uniform(-0.3, 0.3, (2000, 3)) + [0, 0, 0.8]
    good, cut = _ply(pts), _ply(pts)[:-3000]
    (tmp_path / "good.ply").write_bytes(good)
    (tmp_path / "cut.ply").write_bytes(cut)
    client = TestClient(create_app(ServiceState(source=open_source(tmp_path), detector=None)))
    assert client.get("/scenes/good").status_code == 200
    r = client.get("/scenes/cut")
    assert r.status_code == 422 and "cut.ply" in r.json()["detail"] and "truncated" in r.json()["detail"]
