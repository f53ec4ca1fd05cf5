"""Bad bag input: every case ends in a one-line BagError (a ValueError); damage keeps earlier messages."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.writer import Writer as McapFileWriter

from aerotrack_ros.bag import BagError, BagWriter, open_bag


def _bag(path: Path, n: int = 20, fmt: str = "mcap", chunk_size: int = 2048, compression: str = "zstd") -> Path:
    with BagWriter(path, fmt, chunk_size=chunk_size, compression=compression) as w:
        w.add_topic("/s", "std_msgs/msg/String")
        w.add_topic("/n", "std_msgs/msg/UInt8MultiArray")
        ts = w.typestore
        for i in range(n):
            w.write("/s", 1000 + i, ts.types["std_msgs/msg/String"](data=f"msg {i} " + "x" * 1500))
            w.write("/n", 1000 + i, ts.types["std_msgs/msg/UInt8MultiArray"](
                layout=ts.types["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0),
                data=np.full(300, i, np.uint8)))
    return path


def _one_line(err: pytest.ExceptionInfo) -> str:
    text = str(err.value)
    assert "\n" not in text and isinstance(err.value, ValueError)
    return text


def test_missing_file_and_not_an_mcap(tmp_path: Path) -> None:
    with pytest.raises(BagError) as e:
        open_bag(tmp_path / "nope.mcap")
    assert "does not exist" in _one_line(e)
    txt = tmp_path / "notes.mcap"
    txt.write_text("hello, I am not a bag\n")
    with pytest.raises(BagError) as e:
        open_bag(txt)
    assert "not an MCAP" in _one_line(e)
    empty_dir = tmp_path / "dir"
    empty_dir.mkdir()
    with pytest.raises(BagError, match="neither metadata.yaml"):
        open_bag(empty_dir)


@pytest.mark.parametrize("fraction", [0.35, 0.7, 0.97])
def test_truncated_bag_yields_messages_before_damage(tmp_path: Path, fraction: float) -> None:
    good = _bag(tmp_path / "good.mcap", compression="none")
    full = [m.msg.data if m.topic == "/s" else bytes(m.msg.data) for m in open_bag(good).messages()]
    assert len(full) == 40
    data = good.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    r = open_bag(cut)
    got = []
    with pytest.raises(BagError) as e:
        for m in r.messages():
            got.append(m.msg.data if m.topic == "/s" else bytes(m.msg.data))
    assert "truncated or corrupt" in _one_line(e) and f"after {len(got)} messages" in str(e.value)
    assert 0 < len(got) <= len(full)
    if fraction < 0.9:  # cut inside the data section: later messages are lost
        assert len(got) < len(full)
    assert got == full[: len(got)]
    assert r.message_count() is None  # no summary in a cut file


def test_corrupt_bytes_inside_a_chunk(tmp_path: Path) -> None:
    good = _bag(tmp_path / "good.mcap", chunk_size=1 << 20, compression="none")
    data = bytearray(good.read_bytes())
    mid = len(data) // 3
    data[mid: mid + 64] = bytes(64)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(BagError) as e:
        list(open_bag(bad).messages())
    assert "corrupt" in _one_line(e)


def test_truncated_rosbag2(tmp_path: Path) -> None:
    d = _bag(tmp_path / "r2", n=60, fmt="rosbag2")
    f = next(d.glob("*.mcap"))
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError, match="truncated or corrupt"):
        list(open_bag(d).messages())


def test_absent_topic_lists_existing(tmp_path: Path) -> None:
    r = open_bag(_bag(tmp_path / "a.mcap", n=2))
    with pytest.raises(BagError) as e:
        list(r.messages(["/camera/image_raw"]))
    text = _one_line(e)
    assert "'/camera/image_raw'" in text and "/s [std_msgs/msg/String]" in text and "/n" in text
    assert [m.topic for m in r.messages("/n")] == ["/n", "/n"]


def test_empty_bag(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "e.mcap") as w:
        w.add_topic("/s", "std_msgs/msg/String")
    with pytest.raises(BagError) as e:
        open_bag(tmp_path / "e.mcap")
    assert "empty" in _one_line(e)
    with BagWriter(tmp_path / "e2", "rosbag2"):
        pass
    with pytest.raises(BagError, match="empty"):
        open_bag(tmp_path / "e2")


def test_unsupported_encodings_and_storage(tmp_path: Path) -> None:
    p = tmp_path / "json.mcap"
    with open(p, "wb") as fh:
        w = McapFileWriter(fh)
        w.start()
        sid = w.register_schema("Thing", "jsonschema", b"{}")
        cid = w.register_channel("/json", "json", sid)
        w.add_message(cid, log_time=1, data=b'{"a": 1}', publish_time=1)
        w.finish()
    with pytest.raises(BagError) as e:
        list(open_bag(p).messages("/json"))
    assert "encoding 'json'" in _one_line(e)
    with pytest.raises(BagError, match="encoding 'json'"):
        list(open_bag(p).messages())
    d = _bag(tmp_path / "r2", n=2, fmt="rosbag2")
    meta = yaml.safe_load((d / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"]["storage_identifier"] = "sqlite3"
    (d / "metadata.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(BagError, match="storage 'sqlite3'"):
        open_bag(d)
