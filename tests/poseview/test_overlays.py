"""Pictures: software silhouettes agree with the rendered masks; overlays, H.264 videos and plots are written."""

from pathlib import Path

import av
import cv2
import numpy as np

from posebop.images import read_mask
from posebop.layout import DatasetLayout
from posebop.models import model_path, read_ply
from posebop.results import Estimate
from posebop.scene import read_camera_json, read_scene_gt
from poseview.overlays import (
    AngleSeries,
    angle_series,
    plot_angle_series,
    plot_pr_curves,
    silhouette,
    write_scene_overlays,
)


def _tiny(tmp_path: Path) -> Path:
    from synth.generate import generate_dataset
    from tests.synth.conftest import tiny_config

    out = tmp_path / "viz"
    generate_dataset(tiny_config("scene.objects.count=[2, 2]"), out, progress=False)
    return out


def test_silhouette_matches_the_rendered_mask_and_overlays_are_written(tmp_path):
    root = _tiny(tmp_path)
    lay = DatasetLayout(root)
    cam = read_camera_json(lay.camera_json)
    gt = read_scene_gt(lay.scene_file(0, "scene_gt.json"))
    for gt_id, g in enumerate(gt[0]):
        sil = silhouette(read_ply(model_path(lay.models_dir, g.obj_id)), g.T_co, cam.K, cam.width, cam.height)
        mask = read_mask(lay.mask(0, 0, gt_id))
        iou = (sil & mask).sum() / max((sil | mask).sum(), 1)
        assert iou > 0.9
    est = [Estimate(0, im, g.obj_id, 1.0, g.T_co) for im, insts in gt.items() for g in insts]
    shifted = []
    for e in est:
        T = e.T_co.copy()
        T[0, 3] += 0.02
        shifted.append(Estimate(e.scene_id, e.im_id, e.obj_id, 1.0, T))
    files = write_scene_overlays(root, 0, shifted, est, tmp_path / "ov", every=1)
    pngs = [f for f in files if f.suffix == ".png"]
    assert len(pngs) == 3
    videos = [f for f in files if f.suffix == ".mp4"]
    with av.open(str(videos[0])) as container:  # browser-playable: H.264, every overlaid frame, the camera size
        stream = container.streams.video[0]
        assert stream.codec_context.name == "h264"
        decoded = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
    assert len(videos) == 1 and len(decoded) == 3 and decoded[0].shape == (cam.height, cam.width, 3)
    img = cv2.cvtColor(cv2.imread(str(pngs[0])), cv2.COLOR_BGR2RGB).astype(int)
    red = (img[..., 0] > 200) & (img[..., 1] < 80) & (img[..., 2] < 80)
    green = (img[..., 1] > 180) & (img[..., 0] < 100) & (img[..., 2] < 120)
    assert red.sum() > 20 and green.sum() > 20


def test_angle_series_and_plots(tmp_path):
    root = _tiny(tmp_path)
    gt = read_scene_gt(DatasetLayout(root).scene_file(0, "scene_gt.json"))
    est = [Estimate(0, im, insts[0].obj_id, 1.0, insts[0].T_co) for im, insts in gt.items()]
    s = angle_series(root, 0, 0, est, "ground truth")
    assert len(s.t) == 3 and np.allclose(s.angle_deg, 0.0, atol=1e-4)  # static object: no rotation in the world
    out = plot_angle_series([s, AngleSeries("x", s.t, s.angle_deg + 1.0)], tmp_path / "fig1.png")
    assert out.stat().st_size > 5000
    pr = plot_pr_curves({"a": ([0.1, 0.5], [0.9, 0.6])}, tmp_path / "pr.png", points={"per-frame": (0.4, 0.7)})
    assert pr.stat().st_size > 5000


def test_overlay_frames_carry_labels_and_a_frame_stamp(tmp_path):
    """A frame decoded from the video: the stamp (scene, frame, time) is drawn at the bottom-left, each outline's
    label (name and score) above it; an estimate far from every GT object is dashed and says so; a track held
    but not output is grey and says so."""
    from posebop.images import read_rgb
    from poseview.overlays import GREEN, INVALID, RED, TEXT_BG, font_scale, frame_outlines, object_name

    root = _tiny(tmp_path)
    lay = DatasetLayout(root)
    cam = read_camera_json(lay.camera_json)
    gt = read_scene_gt(lay.scene_file(0, "scene_gt.json"))
    est = [Estimate(0, im, g.obj_id, 0.75, g.T_co) for im, insts in gt.items() for g in insts[:1]]
    files = write_scene_overlays(root, 0, est, [], tmp_path / "ov", every=100)
    video = next(f for f in files if f.suffix == ".mp4")
    with av.open(str(video)) as container:
        frame = next(container.decode(container.streams.video[0])).to_ndarray(format="rgb24").astype(int)
    raw = read_rgb(lay.rgb(0, 0)).astype(int)
    (tw, th), base = cv2.getTextSize("scene 0  frame 0/2  t 0.00 s", cv2.FONT_HERSHEY_SIMPLEX,
                                     font_scale(cam.width), 1)
    box = (slice(cam.height - th - base - 2, cam.height - 1), slice(1, tw))
    stamp, under = frame[box], raw[box]
    dark = (np.abs(stamp - np.array(TEXT_BG)).max(axis=2) < 40).mean()
    bright = (stamp.min(axis=2) > 150).mean()
    assert dark > 0.4 and bright > 0.05  # a dark box with white text
    assert np.abs(stamp - under).mean() > 20  # drawn over the image
    # the label above the outline of the estimate (in the PNG: H.264 halves the colour resolution), without the
    # legend, which would push it aside at this tiny size: red text on a dark box
    png = next(f for f in write_scene_overlays(root, 0, est, [], tmp_path / "ov2", every=100, video=False,
                                                legend=False))
    frame = cv2.cvtColor(cv2.imread(str(png)), cv2.COLOR_BGR2RGB).astype(int)
    g = gt[0][0]
    sil = silhouette(read_ply(model_path(lay.models_dir, g.obj_id)), g.T_co, cam.K, cam.width, cam.height)
    ys, xs = np.nonzero(sil)
    top = max(int(ys.min()) - 2, th + base + 4)
    area = frame[top - th - base - 4:top, max(int(xs.min()) - 2, 0):int(xs.min()) + tw]
    redish = (area[..., 0] > 150) & (area[..., 1] < 110) & (area[..., 2] < 110)
    dark = (np.abs(area - np.array(TEXT_BG)).max(axis=2) < 30).mean()
    assert redish.sum() > 5 and dark > 0.3
    # what each outline says
    far = g.T_co.copy()
    far[:3, 3] += [0.3, 0.0, 0.0]
    from posebop.models import read_models_info

    diam = {i: m.diameter for i, m in read_models_info(lay.models_dir / "models_info.json").items()}
    near_e, far_e = Estimate(0, 0, g.obj_id, 0.5, g.T_co), Estimate(0, 0, g.obj_id, 0.25, far)
    outlines = frame_outlines([near_e, far_e], [], [(3, g.obj_id, g.T_co, 0.9, True), (4, g.obj_id, far, 0.1, False)],
                              gt[0], diam)
    name = object_name(g.obj_id)
    assert [(o.label, o.dashed, o.color) for o in outlines] == [
        (f"{name} 0.50", False, RED), (f"{name} 0.25 no GT", True, RED),
        (f"T3 {name} 0.90", False, GREEN), (f"T4 {name} not output no GT", True, INVALID)]
    assert name != f"obj {g.obj_id}"  # a HOPE name
