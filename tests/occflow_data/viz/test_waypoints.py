"""Any model's prediction over the 8 waypoints: overlay, compare frames, filmstrip, GIF, file names."""

import numpy as np
import pytest
from PIL import Image

from occflow_data.schema.ids import id_filename
from occflow_data.viz import Scene, compare_frame, filmstrip, overlay_image, save_prediction_pictures, style


def _rgb(c):
    return np.array([int(round(v * 255)) for v in c])


@pytest.fixture()
def scene_and_prediction(challenge_sample):
    scene = Scene.from_sample(challenge_sample)
    t = scene.truth
    pred = {"observed_occupancy": t["observed_occupancy"] * 0.5,
            "occluded_occupancy": np.zeros_like(t["occluded_occupancy"]), "flow": t["flow"].copy()}
    return scene, pred


def test_overlay_fills_the_prediction_and_outlines_the_truth(scene_and_prediction):
    scene, pred = scene_and_prediction
    img = overlay_image(scene, 0, pred, scale=2).astype(int)
    assert img.shape == (512, 512, 3)
    obs = scene.truth["observed_occupancy"][0] > 0
    inner = obs & np.roll(obs, 1, 0) & np.roll(obs, -1, 0) & np.roll(obs, 1, 1) & np.roll(obs, -1, 1)
    r, c = np.nonzero(inner)
    i = len(r) // 2
    px = img[2 * r[i] + 1, 2 * c[i] + 1]
    # half-probability blue over whatever was below it (road, or the history of that cell)
    assert abs(int(px[2]) - int(px[0])) > 40 and px[2] > px[1] > px[0]
    line = np.abs(img - _rgb(style.OBSERVED_LINE)).max(axis=-1) < 60
    assert line.sum() > 50  # the true outline


def test_compare_frame_and_filmstrip_sizes(scene_and_prediction):
    scene, pred = scene_and_prediction
    im = compare_frame(scene, 3, pred, scale=1)
    assert im.width >= 3 * 256 and im.height >= 3 * 256  # rows: observed, occluded, flow
    alone = compare_frame(Scene(scene.scenario_id, scene.grid, scene.planes), 3, pred, scale=1)  # no truth: test split
    assert alone.width < im.width
    strip = filmstrip(scene, pred, scale=1)
    assert strip.width >= 4 * 256 and strip.height >= 2 * 256
    with pytest.raises(ValueError, match="prediction lacks 'flow'"):
        compare_frame(scene, 0, {k: v for k, v in pred.items() if k != "flow"})


def test_pictures_per_waypoint_gif_and_safe_names(scene_and_prediction, tmp_path):
    scene, pred = scene_and_prediction
    scene = Scene("../odd id", scene.grid, scene.planes, truth=scene.truth)
    paths = save_prediction_pictures(tmp_path / "pics", scene, pred, scale=1)
    name = id_filename("../odd id")
    assert "/" not in name and [p.name for p in paths] == (
        [f"{name}_wp{k}.png" for k in range(1, 9)] + [f"{name}.gif", f"{name}_overlay.png"])
    assert all(p.parent == tmp_path / "pics" for p in paths)
    gif = Image.open(paths[8])
    assert gif.n_frames == 8 and gif.info["loop"] == 0


def test_two_predicted_classes_never_blend_into_grey():
    from occflow_data.viz import layers

    img = layers.blank(2)
    obs = np.array([[0.3, 0.8], [0.0, 0.5]], np.float32)
    occ = np.array([[0.6, 0.1], [0.0, 0.5]], np.float32)
    out = layers.occupancy(img, obs, occ)
    white = np.ones(3)
    assert np.allclose(out[0, 0], white * 0.4 + np.asarray(style.OCCLUDED) * 0.6)  # the likelier class, its opacity
    assert np.allclose(out[0, 1], white * 0.2 + np.asarray(style.OBSERVED) * 0.8)
    assert np.allclose(out[1, 0], white)


@pytest.mark.parametrize("sid", ["../../escape", "/tmp/abs/escape", "a/../../b", "..", "x\\..\\y"])
def test_an_id_never_names_a_path_outside_the_directory(tmp_path, sid):
    pred = {"observed_occupancy": np.zeros((8, 256, 256), np.float32),
            "occluded_occupancy": np.zeros((8, 256, 256), np.float32), "flow": np.zeros((8, 256, 256, 2), np.float32)}
    out = tmp_path / "deep" / "pics"
    paths = save_prediction_pictures(out, Scene(sid, None, None), pred, scale=1)  # no input, no truth (test split)
    assert all(p.parent == out and p.name.startswith(id_filename(sid)) for p in paths)
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in paths)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deep"]
    assert sorted(p.name for p in (tmp_path / "deep").iterdir()) == ["pics"]


@pytest.mark.parametrize("predicted", [True, False])
def test_overlay_legend_swatches_are_the_hues_they_stand_for(predicted):
    from occflow_data.viz.waypoints import overlay_legend_entries

    entries = overlay_legend_entries(predicted)
    hues = {style.OBSERVED, style.OCCLUDED, style.OBSERVED_LINE, style.OCCLUDED_LINE, style.SDC_LINE}
    assert all(colour in hues for _, colour, _ in entries)  # no grey stand-in for a blue or orange fill
    assert {label.split(",")[0] for label, _, _ in entries} >= {"true observed", "true occluded"}


def test_pictures_follow_the_datasets_waypoint_count(tmp_path):
    """An Argoverse 2 truth has 6 waypoints: 6 compare frames, a 6-frame GIF, a 6-panel filmstrip; a prediction of
    another count is refused."""
    from occflow_data.viz.waypoints import check_prediction

    rng = np.random.default_rng(0)
    occ = (rng.random((6, 256, 256)) > 0.995).astype(np.float32)
    truth = {"observed_occupancy": occ, "occluded_occupancy": np.zeros_like(occ), "flow_origin_occupancy": occ,
             "flow": np.zeros((6, 256, 256, 2), np.float32)}
    pred = {"observed_occupancy": occ * 0.5, "occluded_occupancy": np.zeros_like(occ), "flow": truth["flow"]}
    scene = Scene("av2-scene", truth=truth)
    assert scene.num_waypoints == 6
    paths = save_prediction_pictures(tmp_path, scene, pred, scale=1.0)
    assert [p.name for p in paths] == [f"av2-scene_wp{k}.png" for k in range(1, 7)] + ["av2-scene.gif",
                                                                                   "av2-scene_overlay.png"]
    assert Image.open(paths[6]).n_frames == 6
    with pytest.raises(ValueError, match=r"must have shape \(6, 256, 256\)"):
        check_prediction({k: v[:5] for k, v in pred.items()}, 6)
