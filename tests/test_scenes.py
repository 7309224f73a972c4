"""The scene generator: determinism, exact truth, labels, camera flow, textures, files, validation."""

from __future__ import annotations

import configparser
import json
import time

import cv2
import numpy as np
import pytest

from bbme.evaluation import load_sequence
from bbme.evaluation import scenes as S
from bbme.evaluation.renderer import World
from bbme.evaluation.sequence import LABELS, TruthBox

SMALL = dict(width=320, height=240, noise=1.0, lens_blur=0.0)


def spec(**kwargs) -> S.SceneSpec:
    return S.SceneSpec(**{**SMALL, "frames": 12, **kwargs})


def frames_of(sequence) -> list[np.ndarray]:
    return list(sequence.frames())


@pytest.fixture(scope="module")
def small_suite():
    """The small suite, every frame rendered and the truth computed once, with the time it took."""
    start = time.perf_counter()
    sequences = S.suite("small")
    rendered = [(seq, frames_of(seq), {i: seq.boxes(i) for i in range(seq.frame_count)}) for seq in sequences]
    return rendered, time.perf_counter() - start


# -- the small suite ------------------------------------------------------------------------------------

def test_small_suite_covers_every_camera_motion_and_renders_in_seconds(small_suite):
    rendered, seconds = small_suite
    assert {seq.camera for seq, _, _ in rendered} == set(S.CAMERA_MOTIONS)
    for seq, frames, _ in rendered:
        assert seq.kind == "generated" and len(frames) == seq.frame_count == 24
        assert all(f.shape == (240, 320, 3) and f.dtype == np.uint8 for f in frames)
        json.dumps(seq.info)  # JSON-ready
    assert len({seq.name for seq, _, _ in rendered}) == len(rendered)
    # A few seconds on an idle 2-core machine; the bound only catches a renderer gone badly slow.
    assert seconds < 90, f"the small suite took {seconds:.1f} s"


@pytest.mark.parametrize("seed, frames", [(0, None), (1, 30), (2, 300)])
def test_standard_suite_covers_the_matrix(seed, frames):
    sequences = S.suite("standard", seed=seed, frames=frames)
    assert len(sequences) == 56 and len({s.name for s in sequences}) == 56
    specs = [S.spec_from_dict(s.info["spec"]) for s in sequences]
    for motion in S.CAMERA_MOTIONS:
        mine = [(seq, sp) for seq, sp in zip(sequences, specs) if seq.camera == motion]
        empty = [sp for seq, sp in mine if not any(w.visible for w in sp.walkers)]
        assert len(empty) == 2, motion
        kinds = {sp.room.left_wall.kind for sp in empty}
        assert "flat" in kinds, motion  # one walker-free sequence with poor texture
        paths = {w.path for _, sp in mine for w in sp.walkers if w.visible}
        assert paths == ({"followed", "approaching"} if motion == "follow"
                         else {"approaching", "crossing", "receding"}), motion
    directions = {w.direction for sp in specs for w in sp.walkers if w.path == "crossing"}
    assert directions == {1, -1}
    assert {sp.fps for sp in specs} == {15.0, 25.0, 30.0}
    assert any(sp.lighting.flicker > 0 for sp in specs) and any(sp.lighting.spots for sp in specs)
    assert any(sp.lighting.gloss > 0 for sp in specs) and any(sp.room.props for sp in specs)
    assert min(w.contrast for sp in specs for w in sp.walkers) < 0.2
    stripes = [t for sp in specs for t in sp.room.textures() if t.kind == "stripes"]
    assert stripes and min(t.scale for t in stripes) < 0.1


def test_small_suite_labels_and_walker_free_sequences(small_suite):
    rendered, _ = small_suite
    seen = set()
    for seq, _, boxes in rendered:
        all_boxes = [b for frame in boxes.values() for b in frame]
        if "empty" in seq.name:
            assert all_boxes == [] and len(seq.truth) == 0 and dict(seq.truth) == {}
        else:
            assert all_boxes, f"{seq.name} has walkers but no truth"
        seen |= {b.label for b in all_boxes}
        for frame, frame_boxes in boxes.items():
            for b in frame_boxes:
                assert 0 <= b.x0 < b.x1 <= 320 and 0 <= b.y0 < b.y1 <= 240 and b.label in LABELS
    assert {"approaching", "crossing", "receding", "followed"} <= seen


def test_same_spec_same_frames_and_boxes(small_suite):
    rendered, _ = small_suite
    seq, frames, boxes = rendered[0]
    again = S.suite("small")[0]
    assert again.info == seq.info
    # A fresh world: textures, clothes, gait phases and noise are built again from the seed.
    world = World(S.spec_from_dict(again.info["spec"]))
    assert all(np.array_equal(world.render(i).image, frames[i]) for i in range(again.frame_count))
    assert {i: again.boxes(i) for i in range(again.frame_count)} == boxes


def test_boxes_are_the_bounding_boxes_of_the_rendered_object_ids(small_suite):
    rendered, _ = small_suite
    for seq, _, boxes in rendered:
        scene = S.spec_from_dict(seq.info["spec"])
        labels = S.motion_labels(scene)
        for index in (0, seq.frame_count // 2, seq.frame_count - 1):
            ids = S.render(scene, index).object_ids
            assert S.boxes_from_ids(ids, labels[index]) == boxes[index]
            for box in boxes[index]:
                inside = ids[box.y0:box.y1, box.x0:box.x1] == box.track_id
                # Tight: the object touches all four sides of its box, and has no pixel outside it.
                assert inside[0].any() and inside[-1].any() and inside[:, 0].any() and inside[:, -1].any()
                assert (ids == box.track_id).sum() == inside.sum()


def test_different_seeds_differ():
    a, b = S.suite("small", seed=1, frames=3)[0], S.suite("small", seed=2, frames=3)[0]
    assert a.info["spec"] != b.info["spec"]
    assert not np.array_equal(next(a.frames()), next(b.frames()))
    one = spec(walkers=(S.Walker("crossing", distance=3.0),), seed=5)
    two = spec(walkers=(S.Walker("crossing", distance=3.0),), seed=6)
    assert not np.array_equal(S.render(one, 0).image, S.render(two, 0).image)


def test_object_ids_cover_what_the_walkers_change_in_the_image():
    walkers = (S.Walker("crossing", distance=3.0, lateral=-0.5, contrast=0.8, clothing="check"),)
    unshadowed = S.Lighting(shadows=0.0)
    with_walker = spec(walkers=walkers, noise=0.0, lighting=unshadowed)
    without = spec(noise=0.0, lighting=unshadowed)
    frame = S.render(with_walker, 6)
    changed = np.abs(frame.image.astype(int) - S.render(without, 6).image.astype(int)).max(axis=2) > 0
    ids = frame.object_ids > 0
    assert ids.sum() > 500
    assert changed[ids].mean() > 0.97
    # Outside the ids only the soft edge (less than half a pixel covered) differs.
    near_edge = cv2.dilate(ids.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert not changed[~near_edge].any()
    # The contact shadow darkens the floor around the feet, outside the box, and leaves the truth alone.
    shadowed = spec(walkers=walkers, noise=0.0, lighting=S.Lighting(shadows=0.6))
    darker = S.render(shadowed, 6).image.astype(int).sum(axis=2) < frame.image.astype(int).sum(axis=2) - 3
    box = S.truth(shadowed)[6][0]
    assert darker[box.y1:box.y1 + 10, box.x0:box.x1].mean() > 0.5
    assert S.truth(shadowed) == S.truth(with_walker)


def test_occluded_walker_box_covers_only_its_visible_part():
    far = S.Walker("crossing", distance=5.0, lateral=0.0, speed=0.5, contrast=0.7)
    near = S.Walker("crossing", distance=2.5, lateral=0.0, direction=-1, speed=0.5, contrast=0.7)
    alone = S.render(spec(walkers=(far,), noise=0.0), 0).object_ids
    behind = S.render(spec(walkers=(far, near), noise=0.0), 0).object_ids
    assert ((behind == 1) & (alone != 1)).sum() == 0
    assert (behind == 1).sum() < 0.5 * (alone == 1).sum()
    assert (behind == 2).sum() > 0


def test_boxes_are_clipped_to_the_frame_and_small_ones_dropped():
    edge = spec(walkers=(S.Walker("crossing", distance=3.0),))  # enters from the left edge
    boxes = [b for i in range(edge.frames) for b in S.truth(edge).get(i, [])]
    assert boxes and min(b.x0 for b in boxes) == 0
    ids = np.zeros((40, 60), np.int16)
    ids[5:20, 10:13] = 1       # 3 px wide: dropped
    ids[5:9, 30:40] = 2        # 4 px high: kept
    assert S.boxes_from_ids(ids, {0: "crossing", 1: "receding"}) == [TruthBox(2, 30, 5, 40, 9, "receding")]
    assert S.MIN_BOX_SIZE == 4


# -- labels follow the motion -----------------------------------------------------------------------------

def _track(scene):
    truth = S.truth(scene)
    return [truth[i][0] for i in sorted(truth)]


def test_approaching_walker_grows_and_is_labelled_approaching():
    boxes = _track(spec(frames=20, walkers=(S.Walker("approaching", distance=5.0, lateral=0.3, speed=1.5),)))
    assert len(boxes) == 20 and {b.label for b in boxes} == {"approaching"}
    assert boxes[-1].y1 - boxes[-1].y0 > 1.15 * (boxes[0].y1 - boxes[0].y0)


def test_relative_motion_gives_distance_and_closing_speed():
    scene = spec(frames=10, camera=S.Camera("forward", speed=0.5),
                 walkers=(S.Walker("approaching", distance=6.0, lateral=0.0, speed=1.0),
                          S.Walker("crossing", distance=4.0, lateral=0.0, speed=1.0, visible=False)))
    motion = S.relative_motion(scene)
    assert all(set(frame) == {1} for frame in motion)  # invisible walkers have no truth
    distance, radial, lateral = motion[0][1]
    assert distance == pytest.approx(6.0) and radial == pytest.approx(-1.5) and lateral == pytest.approx(0.0, abs=1e-9)
    assert motion[9][1][0] == pytest.approx(6.0 - 1.5 * 9 / 30)


def test_receding_walker_shrinks_and_is_labelled_receding():
    boxes = _track(spec(frames=20, walkers=(S.Walker("receding", distance=2.5, lateral=-0.2, speed=1.5),)))
    assert {b.label for b in boxes} == {"receding"}
    assert boxes[-1].y1 - boxes[-1].y0 < 0.85 * (boxes[0].y1 - boxes[0].y0)


@pytest.mark.parametrize("direction", [1, -1])
def test_crossing_walker_moves_sideways_and_is_labelled_crossing(direction):
    walker = S.Walker("crossing", distance=4.0, lateral=-direction * 0.8, direction=direction, speed=1.5)
    boxes = _track(spec(frames=15, walkers=(walker,)))
    assert {b.label for b in boxes} == {"crossing"}
    shift = boxes[-1].center_x - boxes[0].center_x
    assert direction * shift > 30
    heights = [b.y1 - b.y0 for b in boxes]
    assert max(heights) - min(heights) <= 0.1 * max(heights)


def test_driving_toward_a_crossing_walker_keeps_it_crossing_and_a_standing_still_pair_is_unlabelled():
    camera = S.Camera("forward", speed=0.5)
    labels = S.motion_labels(spec(camera=camera, walkers=(S.Walker("crossing", distance=4.0, lateral=-1.0,
                                                                   speed=1.5),)))
    assert {frame[0] for frame in labels} == {"crossing"}
    # A walker receding exactly as fast as the camera drives is still relative to it.
    labels = S.motion_labels(spec(camera=S.Camera("forward", speed=1.0),
                                  walkers=(S.Walker("receding", distance=3.0, speed=1.0),)))
    assert {frame[0] for frame in labels} == {""}


def test_follow_camera_keeps_its_walker_near_the_centre():
    walker = S.Walker("followed", distance=3.5, lateral=-0.5, speed=1.2)
    scene = spec(frames=20, camera=S.Camera("follow", follow_lag=0.1),
                 room=S.Room(left=4.0, right=4.0), walkers=(walker,))
    boxes = _track(scene)
    assert {b.label for b in boxes} == {"followed"}
    assert all(abs(b.center_x - 160) < 25 for b in boxes[3:])
    still = _track(spec(frames=20, room=S.Room(left=4.0, right=4.0),
                        walkers=(S.Walker("crossing", distance=3.5, lateral=-0.5, speed=1.2),)))
    assert abs(still[-1].center_x - still[0].center_x) > 3 * abs(boxes[-1].center_x - boxes[3].center_x)


# -- camera motion: the flow of a walker-free sequence ------------------------------------------------------

def _flow(scene, index=4):
    a = cv2.cvtColor(S.render(scene, index).image, cv2.COLOR_BGR2GRAY)
    b = cv2.cvtColor(S.render(scene, index + 1).image, cv2.COLOR_BGR2GRAY)
    return cv2.calcOpticalFlowFarneback(a, b, None, 0.5, 3, 21, 3, 5, 1.1, 0)


RICH_ROOM = S.Room(left=1.8, right=1.8, ahead=14.0,
                   floor=S.Texture("natural", (100, 110, 120), 0.6, 0.4),
                   left_wall=S.Texture("bricks", (120, 140, 170), 0.7, 0.25),
                   right_wall=S.Texture("natural", (160, 170, 180), 0.8, 0.3),
                   back_wall=S.Texture("natural", (150, 150, 150), 0.8, 0.5))


def test_forward_flow_expands_from_the_focus_of_expansion():
    flow = _flow(spec(frames=8, room=RICH_ROOM, camera=S.Camera("forward", speed=1.5), noise=0.5))
    u, v = flow[..., 0], flow[..., 1]
    band = slice(100, 140)
    assert np.median(u[band, :60]) < -0.3 and np.median(u[band, -60:]) > 0.3   # away from the centre
    assert np.median(v[-50:, 100:220]) > 0.3 and np.median(v[:40, 100:220]) < -0.1  # floor down, ceiling up
    assert abs(np.median(u[band, 140:180])) < 0.15                                  # still at the FOE


def test_pan_flow_is_nearly_uniform():
    flow = _flow(spec(frames=8, room=RICH_ROOM, camera=S.Camera("pan", yaw_rate=20.0), noise=0.5))
    u, v = flow[20:-20, 20:-20, 0], flow[20:-20, 20:-20, 1]
    focal = 160 / np.tan(np.radians(30))
    shift = -focal * np.radians(20.0) / 30.0   # turning right moves the scene left
    columns = np.median(u, axis=0)
    assert np.all(np.abs(columns - shift) < 0.3 * abs(shift))
    assert np.median(np.abs(v)) < 0.15 * abs(shift)


def test_shake_jitters_by_about_its_amplitude():
    scene = spec(frames=12, room=RICH_ROOM, camera=S.Camera("shake", shake=1.5), noise=0.5)
    grey = [cv2.cvtColor(S.render(scene, i).image, cv2.COLOR_BGR2GRAY).astype(np.float32) for i in range(12)]
    shifts = [cv2.phaseCorrelate(a, b)[0] for a, b in zip(grey, grey[1:])]
    magnitude = np.median([np.hypot(*s) for s in shifts])
    assert 0.5 < magnitude < 5.0


# -- textures -------------------------------------------------------------------------------------------

def _back_wall(texture, distance=3.0):
    room = S.Room(left=3.0, right=3.0, ahead=distance, back_wall=texture)
    scene = spec(frames=1, room=room, camera=S.Camera("static", height=1.2), noise=0.0,
                 lighting=S.Lighting(ambient=1.0))
    return cv2.cvtColor(S.render(scene, 0).image, cv2.COLOR_BGR2GRAY).astype(np.float32)[80:130, 100:220]


def test_flat_walls_are_flat_and_natural_ones_are_not():
    def energy(patch):
        gy, gx = np.gradient(patch)
        return float(np.mean(np.hypot(gx, gy)))
    flat = energy(_back_wall(S.Texture("flat", (170, 180, 190), 0.1, 1.0)))
    rich = energy(_back_wall(S.Texture("natural", (150, 150, 150), 0.8, 0.5)))
    assert flat < 0.5 and rich > 5 * flat


def test_stripes_repeat_with_their_period_in_the_image():
    period_m, distance = 0.1, 3.0
    wall = _back_wall(S.Texture("stripes", (180, 180, 180), 0.8, period_m), distance)
    row = wall.mean(axis=0) - wall.mean()
    focal = 160 / np.tan(np.radians(30))
    expected = period_m * focal / (distance - 0.0)
    lags = np.arange(4, 30)
    corr = [np.corrcoef(row[:-lag], row[lag:])[0, 1] for lag in lags]
    assert abs(lags[int(np.argmax(corr))] - expected) <= 1.0
    assert max(corr) > 0.9


def test_reflections_and_flicker_change_brightness_but_not_the_truth():
    lighting = S.Lighting(flicker=0.05, flicker_hz=100.0, gloss=60.0,
                          spots=(S.LightSpot("back", (0.0, 1.0), (1.0, 0.0), 0.4, 80.0),))
    walkers = (S.Walker("approaching", distance=5.0, lateral=0.5),)
    lit = spec(walkers=walkers, lighting=lighting)
    plain = spec(walkers=walkers)
    means = [S.render(lit, i).image.mean() for i in range(4)]
    assert np.ptp(means) > 1.0
    assert S.truth(lit) == S.truth(plain)
    # The spot slides on its own: what it adds to the image moves along the back wall, 1.5 m/s at 4 m.
    room = S.Room(ahead=4.0)
    spot = S.Lighting(spots=(S.LightSpot("back", (-0.5, 1.0), (1.5, 0.0), 0.3, 80.0),))
    added = [S.render(spec(room=room, lighting=spot, noise=0.0), i).image[..., 1].astype(int)
             - S.render(spec(room=room, noise=0.0), i).image[..., 1] for i in (0, 10)]
    centres = [np.argmax(a.sum(axis=0)) for a in added]
    focal = 160 / np.tan(np.radians(30))
    assert abs((centres[1] - centres[0]) - 1.5 * 10 / 30 * focal / 4.0) < 4


def test_jpeg_and_motion_blur_options_render():
    walkers = (S.Walker("crossing", distance=3.0, lateral=0.0, speed=2.0),)
    sharp = S.render(spec(walkers=walkers, noise=0.0), 5).image
    blurred = S.render(spec(walkers=walkers, noise=0.0, motion_blur=0.8), 5).image
    jpeg = S.render(spec(walkers=walkers, noise=0.0, jpeg_quality=40), 5).image
    sharpness = [cv2.Laplacian(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY), cv2.CV_32F).var() for f in (sharp, blurred)]
    assert sharpness[1] < sharpness[0]
    assert 0 < np.abs(jpeg.astype(int) - sharp.astype(int)).mean() < 10


# -- sequences and files -------------------------------------------------------------------------------

def test_make_sequence_is_lazy_and_repeatable():
    scene = spec(frames=4, walkers=(S.Walker("crossing", distance=3.0, lateral=0.0),))
    seq = S.make_sequence(scene, name="one")
    assert seq.name == "one" and seq.camera == "static" and seq.frame_count == 4 and seq.fps == 30.0
    assert S.spec_from_dict(seq.info["spec"]) == scene
    first, second = frames_of(seq), frames_of(seq)
    assert all(np.array_equal(a, b) for a, b in zip(first, second))
    assert sorted(seq.truth) == [0, 1, 2, 3]
    assert S.make_sequence(scene).name.startswith("static-crossing-")


def _read_mot(folder):
    """frame -> the truth boxes sorted by track, as the evaluation harness reads the folder back."""
    read = load_sequence(folder)
    return {i: sorted(read.boxes(i), key=lambda b: b.track_id) for i in read.truth}


@pytest.mark.parametrize("image_format", ["jpg", "png"])
def test_written_sequence_reads_back(tmp_path, image_format):
    scene = spec(frames=5, walkers=(S.Walker("approaching", distance=4.0, lateral=0.4),
                                    S.Walker("crossing", distance=3.0, lateral=-0.6)))
    seq = S.make_sequence(scene, name="written")
    folder = S.write_sequence(seq, tmp_path / "written", image_format=image_format)
    assert _read_mot(folder) == {i: sorted(seq.boxes(i), key=lambda b: b.track_id) for i in seq.truth}
    info = configparser.ConfigParser()
    info.read(folder / "seqinfo.ini")
    section = info["Sequence"]
    assert (section["name"], section["imDir"]) == ("written", "img1")
    assert (section["frameRate"], section["seqLength"]) == ("30", "5")
    assert (section["imWidth"], section["imHeight"], section["imExt"]) == ("320", "240", f".{image_format}")
    images = sorted((folder / "img1").iterdir())
    assert [p.name for p in images] == [f"{i:06d}.{image_format}" for i in range(1, 6)]
    first = cv2.imread(str(images[0]))
    assert first.shape == (240, 320, 3)
    if image_format == "png":
        assert np.array_equal(first, next(seq.frames()))
    meta = json.loads((folder / "sequence.json").read_text())
    assert meta["camera"] == "static" and S.spec_from_dict(meta["info"]["spec"]) == scene
    with pytest.raises(FileExistsError, match="overwrite"):
        S.write_sequence(seq, folder)


def test_walker_free_sequence_writes_an_empty_truth(tmp_path):
    seq = S.make_sequence(spec(frames=2, camera=S.Camera("pan", yaw_rate=10.0)))
    folder = S.write_sequence(seq, tmp_path / "empty")
    assert (folder / "gt" / "gt.txt").read_text() == "" and not (folder / "gt" / "labels.txt").exists()
    assert len(list((folder / "img1").iterdir())) == 2


def test_contact_sheet_is_a_strip_of_frames():
    seq = S.make_sequence(spec(frames=6, walkers=(S.Walker("crossing", distance=3.0, lateral=0.0),)))
    sheet = S.contact_sheet(seq, count=3, tile_width=100)
    assert sheet.shape == (75, 3 * 100 + 2 * 4, 3) and sheet.dtype == np.uint8


# -- validation -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("build, error, words", [
    (lambda: S.Camera("pan"), ValueError, "yaw_rate"),
    (lambda: S.Camera("forward"), ValueError, "speed > 0"),
    (lambda: S.Camera("static", speed=1.0), ValueError, "speed 0"),
    (lambda: S.Camera("shake"), ValueError, "shake > 0"),
    (lambda: S.Camera("zoom"), ValueError, "camera motion"),
    (lambda: S.Camera(hfov="wide"), TypeError, "camera hfov"),
    (lambda: S.Walker(speed=5.0), ValueError, "walker speed"),
    (lambda: S.Walker(direction=0), ValueError, "walker direction"),
    (lambda: S.Walker(path="dancing"), ValueError, "walker path"),
    (lambda: S.Texture("marble"), ValueError, "texture kind"),
    (lambda: S.Texture(colour=(0, 0, 300)), ValueError, "texture colour"),
    (lambda: S.Room(height=5.0), ValueError, "room height"),
    (lambda: S.Room(props=(S.Prop(x=5.0, z=3.0, width=1, depth=1, height=1),)), ValueError, "inside the room"),
    (lambda: S.LightSpot(surface="window"), ValueError, "light spot surface"),
    (lambda: spec(width=10), ValueError, "width"),
    (lambda: spec(width=64.0), TypeError, "width"),
    (lambda: spec(frames=0), ValueError, "frames"),
    (lambda: spec(jpeg_quality=0), ValueError, "jpeg_quality"),
    (lambda: spec(walkers=[S.Camera()]), TypeError, "walkers[0]"),
    (lambda: spec(camera=S.Camera("follow")), ValueError, "exactly one walker"),
    (lambda: spec(walkers=(S.Walker("followed"),)), ValueError, "camera motion 'follow'"),
    (lambda: spec(frames=90, walkers=(S.Walker("approaching", distance=2.0, lateral=0.0, speed=1.5),)),
     ValueError, "within 0.5 m of the camera"),
    (lambda: spec(frames=120, camera=S.Camera("forward", speed=1.5), room=S.Room(ahead=4.0)), ValueError,
     "camera leaves the room"),
    (lambda: spec(frames=60, room=S.Room(props=(S.Prop(x=0.0, z=2.0, width=1, depth=1, height=1),)),
                  walkers=(S.Walker("approaching", distance=4.0, lateral=0.0),)), ValueError, "runs into room props"),
])
def test_bad_specs_are_rejected_naming_the_parameter(build, error, words):
    with pytest.raises(error, match=words.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")
                       .replace("]", r"\]")):
        build()


def test_bad_calls_are_rejected():
    scene = spec(frames=2)
    with pytest.raises(ValueError, match="index"):
        S.render(scene, 2)
    with pytest.raises(TypeError, match="spec"):
        S.render({"frames": 2}, 0)
    with pytest.raises(ValueError, match="suite name"):
        S.suite("huge")
    with pytest.raises(ValueError, match="image_format"):
        S.write_sequence(S.make_sequence(scene), "/nonexistent", image_format="gif")


def test_world_rebuilt_from_spec_matches_cached_render():
    scene = spec(frames=3, walkers=(S.Walker("crossing", distance=3.0, lateral=0.0),))
    assert np.array_equal(World(scene).render(2).image, S.render(scene, 2).image)


# -- the command line ----------------------------------------------------------------------------------

def test_bbme_scenes_writes_a_suite_and_never_overwrites(tmp_path):
    import subprocess
    import sys

    def bbme(*args):
        return subprocess.run([sys.executable, "-m", "bbme", "scenes", *map(str, args)], capture_output=True,
                              text=True, timeout=300)

    listed = bbme("--list")
    assert listed.returncode == 0 and len(listed.stdout.splitlines()) == 6
    out = tmp_path / "scenes"
    done = bbme(out, "--only", "follow", "--frames", "3", "--sheets", "--no-progress")
    assert done.returncode == 0, done.stderr
    name = "small-s0-05-follow-followed-lr"
    assert sorted(p.name for p in out.iterdir()) == [name, f"{name}.png"]
    assert len(list((out / name / "img1").iterdir())) == 3 and (out / name / "gt" / "gt.txt").read_text()
    again = bbme(out, "--only", "follow", "--frames", "3")
    lines = [line for line in again.stderr.splitlines() if line.strip()]
    assert again.returncode == 1 and len(lines) == 1 and "--overwrite" in lines[0]
    bad = bbme(out, "--width", "3")
    assert bad.returncode == 2 and "width" in bad.stderr and "Traceback" not in bad.stderr
