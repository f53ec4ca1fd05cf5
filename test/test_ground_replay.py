"""Ground-station outputs through aerotrack-replay's output MCAP: track lifecycle, detections, annotations,
compressed overlay, CameraInfo passthrough."""

from __future__ import annotations

from itertools import groupby, pairwise
from pathlib import Path

import numpy as np
import pytest
from matplotlib.path import Path as Polygon
from scipy.ndimage import binary_fill_holes
from test_replay import write_bag

from aerotrack_ros import rle
from aerotrack_ros.bag import BagWriter, image_to_rgb, open_bag
from aerotrack_ros.cli.replay import main as replay_main
from aerotrack_ros.overlay import id_colour

ROOT = Path(__file__).resolve().parents[1]
NEW, ACTIVE, LOST, RECOVERED, ENDED = range(5)  # aerotrack_msgs/Track STATE_*
NAMES = {NEW: "NEW", ACTIVE: "ACTIVE", LOST: "LOST", RECOVERED: "RECOVERED", ENDED: "ENDED"}
T = "/aerotrack/"


def replay(tmp: Path, bag: Path, *params: str, frames: int = 0, name: str = "out") -> tuple[int, Path]:
    out = tmp / f"{name}.mcap"
    args = [str(bag), "-o", str(out), "--ytvis", str(tmp / f"{name}.json"), "--no-progress"]
    args += ["--max-frames", str(frames)] if frames else []
    return replay_main(args + [a for p in params for a in ("-p", p)]), out


def read(out: Path, *topics: str) -> dict[str, list]:
    with open_bag(out) as r:
        got: dict[str, list] = {t: [] for t in topics}
        for m in r.messages(list(topics)):
            got[m.topic].append(m.msg)
        return got


@pytest.fixture(scope="module")
def occlusion(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list]:
    """The whole bundled occlusion bag (150 frames, targets vanish and re-appear) through replay."""
    tmp = tmp_path_factory.mktemp("occ")
    code, out = replay(tmp, ROOT / "bags" / "occlusion")
    assert code == 0
    with open_bag(out) as r:
        topics = r.list_topics()
    assert {T + k for k in ("instances", "detections", "tracks", "annotations", "label_image", "overlay",
                            "overlay/compressed")} <= set(topics)
    assert topics[T + "annotations"] == "foxglove_msgs/msg/ImageAnnotations"
    assert T + "camera_info" not in topics  # the bag has no CameraInfo
    return read(out, T + "instances", T + "detections", T + "tracks", T + "annotations", T + "overlay",
                T + "overlay/compressed", "/diagnostics")


def lives(tracks: list) -> dict[int, list[tuple[int, object]]]:
    out: dict[int, list[tuple[int, object]]] = {}
    for msg in tracks:
        for t in msg.tracks:
            out.setdefault(t.global_id, []).append((msg.frame_index, t))
    return out


def runs(life: list[tuple[int, object]]) -> list[str]:
    return [NAMES[s] for s, _ in groupby(t.state for _, t in life)]


def test_track_lifecycle_of_occluded_ids(occlusion: dict[str, list]) -> None:
    insts, tracks = occlusion[T + "instances"], occlusion[T + "tracks"]
    assert len(tracks) == len(insts) == 150
    segment_of = {m.frame_index: m.segment_index for m in insts}
    last_seen: dict[int, int] = {}
    for im, tm in zip(insts, tracks):
        assert (tm.header.stamp, tm.header.frame_id, tm.frame_index, tm.segment_index) == (
            im.header.stamp, im.header.frame_id, im.frame_index, im.segment_index)
        ids = [t.global_id for t in tm.tracks]
        assert ids == sorted(set(ids))  # one entry per id, ascending
        visible = {i.global_id for i in im.instances}
        assert {t.global_id for t in tm.tracks if t.visible} == visible
        last_seen.update(dict.fromkeys(visible, im.frame_index))
        for t in tm.tracks:
            assert (t.state in (NEW, ACTIVE, RECOVERED)) if t.visible else t.state in (ACTIVE, LOST, ENDED)
            assert t.last_seen_frame == last_seen[t.global_id]
            # k = segments since the id was last matched; 0 while matched in this segment
            assert t.segments_since_seen == tm.segment_index - segment_of[t.last_seen_frame]
            assert (t.segments_since_seen == 0) == (t.state in (NEW, ACTIVE, RECOVERED))
    life = lives(tracks)
    every = {i.global_id for m in insts for i in m.instances}
    assert set(life) == every  # every issued id is reported
    for gid, entries in life.items():
        states = runs(entries)
        assert states[0] == "NEW" and entries[0][0] == min(m.frame_index for m in insts
                                                           if gid in {i.global_id for i in m.instances})
        assert states.count("NEW") == 1 and states.count("ENDED") <= 1
        if "ENDED" in states:
            assert states[-1] == "ENDED" and entries[-1][1].segments_since_seen == 3  # lia.t_lost 1: 2 lost segments
            assert states[-2] == "LOST" and entries[-1][0] == entries[-2][0] + 1  # sent once, the frame after
            gone = [m for m in insts if m.frame_index >= entries[-1][0]]
            assert all(gid not in {i.global_id for i in m.instances} for m in gone)  # never issued again
        for a, b in pairwise(states):
            assert (a, b) in {("NEW", "ACTIVE"), ("ACTIVE", "LOST"), ("LOST", "RECOVERED"), ("RECOVERED", "ACTIVE"),
                              ("LOST", "ENDED"), ("NEW", "LOST")}, (gid, states)
        assert all(len(list(g)) == 1 for s, g in groupby(t.state for _, t in entries) if s in (RECOVERED, ENDED))
    # the whole life of one occluded id, and of one that is retired
    back = [g for g, e in life.items() if runs(e)[:5] == ["NEW", "ACTIVE", "LOST", "RECOVERED", "ACTIVE"]]
    retired = [g for g, e in life.items() if runs(e) == ["NEW", "ACTIVE", "LOST", "ENDED"]]
    assert back and retired
    entries = life[back[0]]
    recovered = next(f for f, t in entries if t.state == RECOVERED)
    lost = [f for f, t in entries if t.state == LOST and f < recovered]
    assert recovered == lost[-1] + 1 and all(t.visible is False for f, t in entries if t.state == LOST)
    assert [t.segments_since_seen for f, t in entries if f == lost[0]] == [1]
    first_lost = next(t for f, t in entries if t.state == LOST)
    before = next(i for m in insts if m.frame_index == first_lost.last_seen_frame for i in m.instances
                  if i.global_id == back[0])
    assert (first_lost.x1, first_lost.y1, first_lost.x2, first_lost.y2) == (before.x1, before.y1, before.x2, before.y2)
    # diagnostics count what was built
    vals = {kv.key: kv.value for kv in occlusion["/diagnostics"][-1].status[0].values}
    assert vals["built.tracks"] == vals["built.detections"] == vals["built.annotations"] == "150"
    assert vals["built.overlay"] == vals["built.overlay/compressed"] == str(len(occlusion[T + "overlay"]))


def test_without_lia_every_id_ends_with_its_segment(tmp_path: Path) -> None:
    code, out = replay(tmp_path, ROOT / "bags" / "occlusion", "lia.enabled:=false", frames=60)
    assert code == 0
    life = lives(read(out, T + "tracks")[T + "tracks"])
    assert life and all(runs(e) in (["NEW", "ACTIVE", "ENDED"], ["NEW", "ACTIVE"]) for e in life.values())
    ended = [e[-1] for e in life.values() if e[-1][1].state == ENDED]
    assert ended and all(f % 25 == 0 and t.segments_since_seen == 1 for f, t in ended)  # keyframe_interval 25


def test_detections_carry_the_instance_ids_frame_by_frame(occlusion: dict[str, list]) -> None:
    insts, dets = occlusion[T + "instances"], occlusion[T + "detections"]
    assert len(dets) == len(insts)
    n = 0
    for im, dm in zip(insts, dets):
        assert dm.header.stamp == im.header.stamp and dm.header.frame_id == im.header.frame_id
        assert [d.id for d in dm.detections] == [str(i.global_id) for i in im.instances]
        for d, i in zip(dm.detections, im.instances):
            h = d.results[0].hypothesis
            assert (h.class_id, np.float32(h.score)) == (i.label, np.float32(i.score))
            b = d.bbox
            assert (b.center.position.x - b.size_x / 2, b.center.position.y - b.size_y / 2,
                    b.center.position.x + b.size_x / 2, b.center.position.y + b.size_y / 2) == pytest.approx(
                (i.x1, i.y1, i.x2, i.y2))
            n += 1
    assert n > 500


def outline_ious(insts: list, annotations: list, holes_filled: bool = False) -> list[float]:
    """Each instance's LINE_LOOPs (told apart by their id colour), filled (pixel centres inside), against its
    RLE mask (``holes_filled``: with its holes filled, as outer outlines describe it)."""
    ious = []
    for im, am in zip(insts, annotations):
        assert (am.timestamp.sec, am.timestamp.nanosec) == (im.header.stamp.sec, im.header.stamp.nanosec)
        assert [t.text for t in am.texts] == [f"#{i.global_id} {i.label}" for i in im.instances]
        by_colour: dict[tuple, list] = {}
        for p in am.points:
            assert p.type == 2 and p.timestamp == am.timestamp and len(p.points) >= 3  # LINE_LOOP, an area
            c = p.outline_color
            by_colour.setdefault((c.r, c.g, c.b), []).append(np.array([(q.x, q.y) for q in p.points]))
        for inst in im.instances:
            mask = rle.decode({"size": [inst.mask_height, inst.mask_width], "counts": inst.mask_counts})
            polys = by_colour[tuple(v / 255 for v in id_colour(inst.global_id))]
            x0, y0 = int(inst.x1), int(inst.y1)
            # a pixel more on the right and below (polygons must not leak outside the box either)
            x1, y1 = min(int(inst.x2) + 1, inst.mask_width), min(int(inst.y2) + 1, inst.mask_height)
            ys, xs = np.mgrid[y0:y1, x0:x1]
            centres = np.c_[xs.ravel() + 0.5, ys.ravel() + 0.5]
            filled = np.zeros(len(centres), bool)
            for poly in polys:
                filled |= Polygon(poly).contains_points(centres)
            m = (binary_fill_holes(mask) if holes_filled else mask)[y0:y1, x0:x1].ravel()
            ious.append((filled & m).sum() / (filled | m).sum())
    return ious


def test_annotation_outlines_match_the_masks(occlusion: dict[str, list], tmp_path: Path) -> None:
    """IoU >= 0.9 for every instance of the bag with the default simplification; 0 px: the exact outline."""
    ious = outline_ious(occlusion[T + "instances"], occlusion[T + "annotations"])
    assert len(ious) > 500
    assert min(ious) >= 0.9 and float(np.mean(ious)) >= 0.99, (min(ious), float(np.mean(ious)))
    per_eps = {}
    for eps in (0, 2):
        code, out = replay(tmp_path, ROOT / "bags" / "occlusion", f"annotations_simplify_px:={eps}", frames=10,
                           name=f"e{eps}")
        got = read(out, T + "instances", T + "annotations")
        per_eps[eps] = (outline_ious(got[T + "instances"], got[T + "annotations"], holes_filled=True),
                        sum(len(p.points) for a in got[T + "annotations"] for p in a.points))
    assert code == 0 and min(per_eps[0][0]) == 1.0  # exact: the polygons enclose exactly the (hole-filled) mask
    assert per_eps[2][1] < per_eps[0][1] * 0.8 and min(per_eps[2][0]) < 1.0


def test_compressed_overlay_is_the_overlay_as_jpeg(occlusion: dict[str, list], tmp_path: Path, capsys) -> None:
    raw, jpg = occlusion[T + "overlay"], occlusion[T + "overlay/compressed"]
    assert len(raw) == len(jpg) == 25  # overlay_max_rate 5 Hz: every 6th of 150 frames at 30 Hz, one rate limit
    for r_msg, j_msg in zip(raw, jpg):
        assert j_msg.header == r_msg.header and j_msg.format == "jpeg"
        dec = image_to_rgb(j_msg)
        assert dec.shape == (r_msg.height, r_msg.width, 3)
        assert np.abs(dec.astype(int) - image_to_rgb(r_msg).astype(int)).mean() < 3.0
    sizes = {}
    for q in (20, 95):
        code, out = replay(tmp_path, ROOT / "bags" / "occlusion", f"overlay_jpeg_quality:={q}", frames=12, name=f"q{q}")
        assert code == 0
        sizes[q] = sum(len(m.data) for m in read(out, T + "overlay/compressed")[T + "overlay/compressed"])
    assert sizes[20] * 2 < sizes[95]
    code, _ = replay(tmp_path, ROOT / "bags" / "occlusion", "overlay_jpeg_quality:=101", frames=2, name="bad")
    err = capsys.readouterr().err
    assert code == 2 and "overlay_jpeg_quality" in err and "Traceback" not in err
    code, out = replay(tmp_path, ROOT / "bags" / "occlusion", "publish_overlay:=false", frames=2, name="none")
    with open_bag(out) as r:
        assert code == 0 and not {T + "overlay", T + "overlay/compressed"} & set(r.list_topics())


def _camera_info(ts: object, stamp: int, fx: float) -> object:
    t = ts.types  # type: ignore[attr-defined]
    hdr = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9),
                                   frame_id="cam_optical_recorded")
    roi = t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    k = np.array([fx, 0, 32, 0, fx, 24, 0, 0, 1], np.float64)
    return t["sensor_msgs/msg/CameraInfo"](
        header=hdr, height=48, width=64, distortion_model="plumb_bob", d=np.array([0.1, -0.2, 0, 0, 0.01]), k=k,
        r=np.eye(3).ravel(), p=np.r_[k[:3], 0, k[3:6], 0, k[6:], 0], binning_x=0, binning_y=0, roi=roi)


def test_camera_info_is_passed_through_with_the_image_header(tmp_path: Path) -> None:
    """A recorded CameraInfo (its own stamp and frame_id) goes out with every following image's header."""
    bag = write_bag(tmp_path / "in.mcap", n=20)
    with_info = tmp_path / "info.mcap"
    with open_bag(bag) as r, BagWriter(with_info) as w:
        ts = w.typestore
        for topic, msgtype in r.list_topics().items():
            w.add_topic(topic, msgtype)
        w.add_topic("/camera/camera_info", "sensor_msgs/msg/CameraInfo")
        w.add_topic("/other/camera_info", "sensor_msgs/msg/CameraInfo")
        for m in r.messages(decode=False):
            w.write(m.topic, m.log_time_ns, m.data)
            if m.topic == "/camera/image_raw" and m.log_time_ns < 1_500_000_000:  # calibration changes once
                fx = 500.0 if m.log_time_ns < 1_190_000_000 else 510.0  # images 0-5, then 6-15
                w.write("/camera/camera_info", m.log_time_ns + 1, _camera_info(ts, m.log_time_ns - 7, fx))
            if m.topic == "/camera/image_raw" and abs(m.log_time_ns - 1_500_000_000) < 1000:
                w.write("/other/camera_info", m.log_time_ns + 1, b"\x00\x01broken")
    code, out = replay(tmp_path, with_info, "query:=car")
    assert code == 0
    got = read(out, T + "camera_info", T + "instances")
    infos, insts = got[T + "camera_info"], got[T + "instances"]
    assert len(infos) == 19  # every image after the first CameraInfo
    for info, im in zip(infos, insts[1:]):
        assert info.header.stamp == im.header.stamp and info.header.frame_id == "cam"  # the image's header
        assert (info.width, info.height, info.distortion_model) == (64, 48, "plumb_bob")
        assert list(info.d) == [0.1, -0.2, 0, 0, 0.01]
    assert [float(i.k[0]) for i in infos] == [500.0] * 6 + [510.0] * 13
    # another topic: a message that does not deserialise is skipped and counted, nothing else lost
    code, out = replay(tmp_path, with_info, "query:=car", "camera_info_topic:=/other/camera_info", name="bad")
    got = read(out, T + "instances", "/diagnostics")
    assert code == 4 and len(got[T + "instances"]) == 20
    vals = {kv.key: kv.value for kv in got["/diagnostics"][-1].status[0].values}
    assert vals["skipped.bad_camera_info"] == "1"
    code, out = replay(tmp_path, with_info, "query:=car", "camera_info_topic:=", name="off")
    with open_bag(out) as r:
        assert code == 0 and T + "camera_info" not in r.list_topics()

