import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from annotate.labels.cloud_stats import STATS, cloud_stats, folder_stats, markdown_table, summarise
from model.errors import InputError
from model.io.ga6d_io import write_points

RES = 200  # depth-map pixels a side; clouds sample random pixels of it, as a back-projected image does
DEPTH = 0.6
BOX = (slice(70, 130), slice(60, 140))  # rows, columns: 60 x 80 of 200 x 200 = 12 % of the frame
BOX_SHARE = 60 * 80 / RES**2
HEIGHT = 0.06


def _cloud(depth_map: np.ndarray, n: int = 8192, seed: int = 1, rgb=None) -> np.ndarray:
    """Back-project n random pixels of a depth map (55-degree camera) into an (n, 6) cloud."""
    rng = np.random.default_rng(seed)
    rows, cols = rng.integers(0, RES, n), rng.integers(0, RES, n)
    f = RES / 2 / np.tan(np.radians(27.5))
    z = depth_map[rows, cols]
    x, y = (cols + 0.5 - RES / 2) / f * z, (rows + 0.5 - RES / 2) / f * z
    colours = np.full((n, 3), 0.5) if rgb is None else rgb(rng, n)
    return np.column_stack([x, y, z, colours])


def _box_depth(blur: float = 0.0) -> np.ndarray:
    """A fronto-parallel background at DEPTH with a box HEIGHT towards the camera; blur in pixels."""
    depth = np.full((RES, RES), DEPTH)
    depth[BOX] -= HEIGHT
    return gaussian_filter(depth, blur, mode="nearest") if blur else depth


def test_plane_and_box():
    s = cloud_stats(_cloud(_box_depth()))
    assert list(s) == list(STATS)
    assert s["background_share"] == pytest.approx(1 - BOX_SHARE, abs=0.02)
    assert s["behind_share"] < 0.01
    assert s["plane_tilt_deg"] < 1.0
    assert s["relief_p50"] == pytest.approx(HEIGHT, rel=0.05)
    assert s["relief_rel_p95"] == pytest.approx(HEIGHT / DEPTH, rel=0.05)
    assert s["depth_median"] == pytest.approx(DEPTH)
    assert s["extent_x"] == pytest.approx(0.96 * 2 * DEPTH * np.tan(np.radians(27.5)), rel=0.03)
    assert s["edge_sharpness"] > 0.9  # a ray-cast step: two height levels, nothing between


def test_a_smoothed_box_has_softer_edges():
    sharp = cloud_stats(_cloud(_box_depth()))["edge_sharpness"]
    soft = cloud_stats(_cloud(_box_depth(blur=4.0)))["edge_sharpness"]
    assert soft < 0.6 < sharp


def test_a_tilted_table_is_still_one_plane():
    """A table seen at 35 degrees from its normal: the plane is found, tilt measured, no false edges."""
    rows = np.arange(RES)[:, None] + 0.5 - RES / 2
    f = RES / 2 / np.tan(np.radians(27.5))
    # plane through (0, 0, DEPTH) with normal (0, -sin t, -cos t): z = DEPTH / (1 - tan(t) * v)
    t = np.radians(35.0)
    depth = np.broadcast_to(DEPTH / (1 - np.tan(t) * rows / f), (RES, RES)).copy()
    s = cloud_stats(_cloud(depth))
    assert s["background_share"] > 0.99
    assert s["plane_tilt_deg"] == pytest.approx(35.0, abs=0.5)
    assert s["edge_sharpness"] == 0.0  # no depth edge at all


def test_colour_statistics():
    flat = cloud_stats(_cloud(_box_depth()))
    noisy = cloud_stats(_cloud(_box_depth(), rgb=lambda rng, n: rng.uniform(0, 1, (n, 3))))
    assert flat["colour_texture"] == 0.0 and flat["colour_std"] == 0.0 and flat["saturation_mean"] == 0.0
    assert flat["brightness_mean"] == pytest.approx(0.5)
    assert noisy["colour_texture"] > 0.2 and noisy["colour_std"] > 0.25


def test_deterministic_for_a_seed():
    points = _cloud(_box_depth(blur=2.0), seed=5)
    assert cloud_stats(points, seed=3) == cloud_stats(points, seed=3)
    a, b = cloud_stats(points, seed=0), cloud_stats(points, seed=1)
    assert a["background_share"] == pytest.approx(b["background_share"], abs=0.01)


@pytest.mark.parametrize(
    "points, message",
    [
        (np.zeros((0, 6)), "at least"),
        (np.ones((10, 6)), "at least"),
        (np.ones((100, 3)), "expected (N, 6)"),
        ([[0.0] * 6] * 100, "numpy array"),
    ],
)
def test_empty_tiny_or_malformed_clouds_are_input_errors(points, message):
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        cloud_stats(points)


def test_bad_values_are_input_errors():
    good = _cloud(_box_depth(), n=256)
    for column, value, message in [(2, np.nan, "NaN"), (2, -0.1, "z <= 0"), (4, 255.0, "rgb in")]:
        bad = good.copy()
        bad[3, column] = value
        with pytest.raises(InputError, match=message):
            cloud_stats(bad)


def test_folder_stats_skips_bad_files_with_a_reason(tmp_path):
    write_points(tmp_path, "a", _cloud(_box_depth(), n=1024))
    write_points(tmp_path, "b", _cloud(_box_depth(blur=3.0), n=1024))
    write_points(tmp_path, "tiny", _cloud(_box_depth(), n=8))
    (tmp_path / "pc" / "truncated.npy").write_bytes((tmp_path / "pc" / "a.npy").read_bytes()[:300])
    (tmp_path / "pc" / "empty.npy").write_bytes(b"")
    skipped, ticks = {}, []
    rows = folder_stats(tmp_path, on_skip=skipped.__setitem__, progress=ticks.append)
    assert [r["scene"] for r in rows] == ["a", "b"]
    assert set(skipped) == {"empty", "tiny", "truncated"} and all(skipped.values())
    assert len(ticks) == 5
    assert [r["scene"] for r in folder_stats(tmp_path, limit=1, on_skip=None)] == ["a"]
    summary = summarise(rows)
    assert list(summary) == list(STATS)
    lo, med, hi = summary["edge_sharpness"]
    assert lo == rows[1]["edge_sharpness"] and hi == rows[0]["edge_sharpness"] and lo <= med <= hi


def test_summarise_needs_rows_and_the_table_has_one_row_per_stat():
    with pytest.raises(InputError):
        summarise([])
    rows = [cloud_stats(_cloud(_box_depth(blur=b), n=2048)) for b in (0.0, 3.0)]
    table = markdown_table({"sharp+soft": summarise(rows), "sharp": summarise(rows[:1])})
    lines = table.splitlines()
    assert lines[0] == "| stat | sharp+soft | sharp |" and len(lines) == 2 + len(STATS)
    assert all(f"`{name}`" in line for name, line in zip(STATS, lines[2:]))
    assert "–" in lines[2] and "(" in lines[2]
