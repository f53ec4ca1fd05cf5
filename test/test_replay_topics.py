"""``aerotrack-replay --topics``: what is written is chosen like ``ros2 bag record``; ``--output`` and ``--ytvis``
each optional (not both); the messages of a narrowed run and the results of a YouTube-VIS-only run are the
bytes of the default run's."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from aerotrack_ros.bag import open_bag
from aerotrack_ros.cli.replay import main as replay_main

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / "bags" / "raw_short.mcap"


def _messages(bag: Path) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    with open_bag(bag) as r:
        for m in r.messages(list(r.list_topics()), decode=False):
            out.setdefault(m.topic, []).append(bytes(m.data))
    return out


@pytest.fixture(scope="module")
def default_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("default")
    assert replay_main([str(BAG), "-o", str(d / "all.mcap"), "--ytvis", str(d / "all.json"), "--no-progress"]) == 0
    return d / "all.mcap", d / "all.json"


def test_topics_narrow_the_bag_to_the_same_messages(tmp_path: Path, default_run: tuple[Path, Path],
                                                    capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "some.mcap"
    assert replay_main([str(BAG), "-o", str(out), "--topics", "/aerotrack/tracks", "instances", "/diagnostics",
                        "--no-progress"]) == 0
    got, want = _messages(out), _messages(default_run[0])
    assert sorted(got) == ["/aerotrack/instances", "/aerotrack/tracks", "/diagnostics"]
    assert len(want) > 3  # the default run wrote every output topic
    for topic in ("/aerotrack/instances", "/aerotrack/tracks"):  # (diagnostics count what was built: fewer)
        assert got[topic] == want[topic], topic
    assert len(got["/diagnostics"]) == len(want["/diagnostics"])
    text = capsys.readouterr().out
    assert f"wrote {out} (topics /aerotrack/instances, /aerotrack/tracks, /diagnostics)" in text
    assert "YouTube-VIS" not in text and not list(tmp_path.glob("*.json"))


def test_ytvis_only_writes_the_same_results_and_no_bag(tmp_path: Path, default_run: tuple[Path, Path],
                                                       capsys: pytest.CaptureFixture) -> None:
    res = tmp_path / "r.json"
    assert replay_main([str(BAG), "--ytvis", str(res), "--no-progress"]) == 0
    assert res.read_bytes() == default_run[1].read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]
    text = capsys.readouterr().out
    assert f"wrote {res} (YouTube-VIS results" in text and ".mcap" not in text


@pytest.mark.parametrize(("argv", "message"), [
    ([], "nothing to write: pass --output OUT.mcap and/or --ytvis RESULTS.json"),
    (["--ytvis", "{d}/r.json", "--topics", "tracks"], "--topics selects what --output holds"),
    (["-o", "{d}/o.mcap", "--topics", "/aerotrack/nope"], "--topics: unknown output topic(s) '/aerotrack/nope'"),
    (["-o", "{d}/o.mcap", "--topics", "camera_info"], "needs CameraInfo in the bag"),
    (["-o", "{d}/o.mcap", "--topics", "overlay", "-p", "publish_overlay:=false"], "need publish_overlay:=true"),
    (["-o", "{d}/o.mcap", "--topics", "/aerotrack/tracks/geo"], "/aerotrack/tracks/geo need geo.fix_topic"),
])
def test_bad_selection_is_one_line_and_writes_nothing(tmp_path: Path, argv: list[str], message: str) -> None:
    r = subprocess.run([sys.executable, "-m", "aerotrack_ros.cli.replay", str(BAG), "--no-progress",
                        *(a.format(d=tmp_path) for a in argv)], capture_output=True, text=True, check=False)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and message in r.stderr, r.stderr
    assert not list(tmp_path.iterdir())
