"""Each default and each validation rule lives once (the config dataclasses); retired parameters still load.

Through the user entry points: ``aerotrack-replay -p`` and params files, ``aerotrack-node -p``, and the
Python API's dataclasses, which refuse a bad value with the same one-line message as the CLIs.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from aerotrack_ros.backends import RECOGNIZERS, SEGMENTERS, config_class, load_class
from aerotrack_ros.backends.detections import DetectionsRecognizerConfig
from aerotrack_ros.backends.flow_state import REMOVED_FIELDS, FlowSegmenterConfig
from aerotrack_ros.cli import replay as replay_cli
from aerotrack_ros.core.engine import EngineConfig
from aerotrack_ros.core.fields import rule_of
from aerotrack_ros.core.lia import LIAConfig
from aerotrack_ros.core.recognizer import RecognizerConfig
from aerotrack_ros.frame_options import FrameOptions
from aerotrack_ros.params import CORE_PARAMS, NODE_PARAMS, RETIRED, known_params, resolve, retired_params
from aerotrack_ros.params.table import default_of, param_name
from aerotrack_ros.ros import node as node_cli

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / "bags" / "raw_short.mcap"
TABLE = {**CORE_PARAMS, **NODE_PARAMS}
# the dataclasses behind the table (prefix of their parameters); the back-ends' own fields are read from
# their config dataclasses directly (known_params)
TABLE_CLASSES = [(EngineConfig, ""), (RecognizerConfig, "recognizer."), (LIAConfig, "lia."), (FrameOptions, "")]
BACKEND_CLASSES = [(FlowSegmenterConfig, "segmenter."), (DetectionsRecognizerConfig, "recognizer.")]
# every back-end's config: (class, prefix, the -p that selects the back-end)
ALL_BACKENDS = [(config_class(load_class(reg, n, kind)), f"{kind}.", [f"{kind}.backend:={n}"])
                for reg, kind in ((RECOGNIZERS, "recognizer"), (SEGMENTERS, "segmenter")) for n in reg]


def test_every_table_default_is_its_dataclass_default() -> None:
    fields = {param_name(f, prefix): default_of(f) for cls, prefix in TABLE_CLASSES for f in dataclasses.fields(cls)}
    assert len(fields) == sum(len(dataclasses.fields(c)) for c, _ in TABLE_CLASSES)  # no two fields on one name
    assert {n: (TABLE[n].default if n in TABLE else "missing", d) for n, d in fields.items()
            if n not in TABLE or TABLE[n].default != d or type(TABLE[n].default) is not type(d)} == {}
    for cls, prefix in TABLE_CLASSES:  # ... and every rule is the table's range
        for f in dataclasses.fields(cls):
            r, p = rule_of(f), TABLE[param_name(f, prefix)]
            if r is not None:
                assert (p.lo, p.hi, p.choices, p.lo_open) == (r.lo, r.hi, r.choices, r.lo_open), f.name
    # what the node and the CLIs resolve with nothing given is what the Python API's dataclasses hold
    s = resolve({})
    assert (s.engine, s.recognizer, s.lia) == (EngineConfig(), RecognizerConfig(), LIAConfig())
    assert FrameOptions.from_settings(s.node) == FrameOptions()
    assert s.engine.recognizer_timeout_s == 30.0  # the node's / CLIs' value, now the dataclass's too
    # the back-ends' fields are their dataclasses' defaults (the node's recognizer.wait_s too)
    known = known_params("detections", "flow")
    for cls, prefix in BACKEND_CLASSES:
        assert {f.name: known[prefix + f.name] for f in dataclasses.fields(cls)} == \
            {f.name: default_of(f) for f in dataclasses.fields(cls)}


def _bad_values() -> list[tuple[type, str, str, object, list[str]]]:
    """(dataclass, field, parameter, a value its rule refuses, the -p selecting its back-end) for every field
    with a bound or choices, of the table's dataclasses and of every back-end's config."""
    out, seen = [], set()
    for cls, prefix, select in [(c, p, []) for c, p in TABLE_CLASSES] + ALL_BACKENDS:
        for f in dataclasses.fields(cls):
            r = rule_of(f)
            if r is None:
                continue
            if r.choices:
                bad: object = "nope"
            elif r.lo is not None:
                bad = r.lo if r.lo_open else r.lo - 1
            elif r.hi is not None:
                bad = r.hi + 1
            else:
                continue
            if isinstance(default_of(f), int) and not isinstance(default_of(f), bool):
                bad = int(bad)  # type: ignore[call-overload]
            name = param_name(f, prefix)
            if name != "recognizer.wait_s" and (name, bad) not in seen:  # replay sets wait_s to 0 itself (offline)
                seen.add((name, bad))
                out.append((cls, f.name, name, bad, select))
    return out


BAD = _bad_values()


@pytest.mark.parametrize(("cls", "field", "name", "bad", "select"), BAD,
                         ids=[f"{b[0].__name__}.{b[1]}" for b in BAD])
def test_out_of_range_refused_alike_by_the_python_api_and_by_p(cls, field, name, bad, select, tmp_path,
                                                               capsys) -> None:
    with pytest.raises(ValueError) as err:
        cls(**{field: bad})
    message = str(err.value)
    assert message.startswith(f"parameter {name} must be ") and message.endswith(f"got {bad!r}"), message
    raw = bad if isinstance(bad, str) else repr(bad)
    args = [str(BAG), "--ytvis", str(tmp_path / "r.json"), *[a for p in select for a in ("-p", p)], "-p",
            f"{name}:={raw}"]
    assert replay_cli.main(args) == 2
    # the node refuses it before it starts (rclpy is not initialised: main returns at once)
    assert node_cli.main(["--ros-args", *args[3:]]) == 2
    assert capsys.readouterr().err.splitlines() == [f"aerotrack-replay: error: {message}",
                                                    f"aerotrack-node: error: {message}"]
    assert not (tmp_path / "r.json").exists()


def test_a_bad_value_is_one_line_and_exit_2_from_the_command_line(tmp_path: Path) -> None:
    p = subprocess.run([sys.executable, "-m", "aerotrack_ros.cli.replay", str(BAG), "--ytvis", str(tmp_path / "r.json"),
                        "-p", "keyframe_interval:=0"], capture_output=True, text=True, check=False)
    assert p.returncode == 2
    want = "aerotrack-replay: error: parameter keyframe_interval must be an integer in [1, 100000], got 0"
    assert p.stderr.splitlines() == [want]


def _removed() -> dict[str, object]:
    """Every removed parameter (for the default back-ends) with a value other than its former default."""
    out = {}
    for name, entry in retired_params("detections", "flow").items():
        if entry.removed:
            d = entry.default
            out[name] = (not d) if isinstance(d, bool) else d + 1 if isinstance(d, int) else d + 0.5
    return out


REMOVED = _removed()


def test_the_removed_parameters_are_the_fixed_constants() -> None:
    assert set(REMOVED) == {"threads"} | {f"segmenter.{f}" for f in REMOVED_FIELDS}
    assert not {f.name for f in dataclasses.fields(FlowSegmenterConfig)} & set(REMOVED_FIELDS)
    assert set(RETIRED) >= {"threads", "image_qos.reliability", "image_qos.depth", "output_qos.reliability",
                            "output_qos.depth"}
    # a removed field of one back-end is not a parameter of another
    other = next(n for n in SEGMENTERS if not getattr(load_class(SEGMENTERS, n, "segmenter"), "removed_fields", {}))
    assert "segmenter.search_px" not in known_params("detections", other) or other == "flow"
    assert config_class(load_class(SEGMENTERS, "flow", "segmenter")) is FlowSegmenterConfig


def _replay(tmp_path: Path, tag: str, extra: list[str]) -> tuple[bytes, bytes, str]:
    out, res = tmp_path / f"{tag}.mcap", tmp_path / f"{tag}.json"
    p = subprocess.run([sys.executable, "-m", "aerotrack_ros.cli.replay", str(BAG), "-o", str(out), "--ytvis", str(res),
                        "--no-progress", "--max-frames", "6", *extra], capture_output=True, text=True, check=False)
    assert p.returncode in (0, 4), p.stderr
    return out.read_bytes(), res.read_bytes(), p.stderr


@pytest.mark.parametrize("via", ["-p", "params file"])
def test_every_removed_parameter_still_loads_with_a_warn(via: str, tmp_path: Path) -> None:
    if via == "-p":
        extra = [a for n, v in REMOVED.items() for a in ("-p", f"{n}:={v!r}")]
    else:
        tree: dict = {}
        for n, v in REMOVED.items():
            node = tree
            *parents, leaf = n.split(".")
            for part in parents:
                node = node.setdefault(part, {})
            node[leaf] = v
        f = tmp_path / "old.yaml"
        f.write_text(yaml.safe_dump({"/**": {"ros__parameters": tree}}))
        extra = ["--params-file", str(f)]
    plain = _replay(tmp_path, "plain", [])
    old = _replay(tmp_path, "old", extra)
    assert old[:2] == plain[:2]  # ignored: the same bytes
    warns = [ln for ln in old[2].splitlines() if ln.startswith("WARNING aerotrack_ros.params: parameter ")]
    assert len(warns) == len(REMOVED), old[2]
    for name, value in REMOVED.items():  # one WARN per parameter, naming it and what replaced it
        (line,) = [w for w in warns if f" {name}:=" in w]
        assert f"{name}:={value!r} was removed and is ignored" in line and "delete it" in line
        assert ("fixed at" in line) if name.startswith("segmenter.") else ("serial" in line)
    assert "was removed" not in plain[2]


def test_a_deprecated_parameter_warns_naming_its_replacement(caplog) -> None:
    s = resolve({"image_qos.depth": 7, "output_qos.reliability": "best_effort"})
    assert s.node["image_qos.depth"] == 7  # still applies
    assert [w.split(":")[0] for w in s.warnings] == [
        f"parameter {n} is deprecated (accepted for one release)" for n in ("image_qos.depth", "output_qos.reliability")]
    assert "qos_overrides./camera/image_raw.subscription.depth" in s.warnings[0]
    assert resolve({"image_qos.depth": 5}).warnings == []  # at its default: nothing to say
