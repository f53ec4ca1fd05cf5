"""config/aerotrack.yaml lists every parameter with the defaults of the parameter table."""

from __future__ import annotations

from pathlib import Path

import pytest

from aerotrack_ros.params import (
    CORE_PARAMS,
    NODE_PARAMS,
    known_params,
    load_params_file,
    parse_overrides,
    resolve,
)

CONFIG = Path(__file__).resolve().parents[1] / "config" / "aerotrack.yaml"


def test_config_file_equals_the_parameter_table() -> None:
    cfg = load_params_file(CONFIG)
    known = known_params("detections", "flow")
    assert {k: v for k, v in cfg.items() if k not in known} == {}
    assert {k: (cfg[k], known[k]) for k in cfg if cfg[k] != known[k]} == {}
    required = set(CORE_PARAMS) | set(NODE_PARAMS) | {k for k in known if k.startswith("recognizer.")}
    assert sorted(required - set(cfg)) == []
    s = resolve(cfg)
    assert (s.lia.tau_life, s.lia.rho_min, s.lia.rho_max, s.lia.t_lost) == (0.10, 0.30, 4.5, 1)
    assert s.recognizer_backend == "detections" and s.segmenter_backend == "flow"


def test_overrides_presets_and_errors(tmp_path: Path) -> None:
    p = parse_overrides(["query:=car, person", "lia.enabled:=false", "keyframe_interval:=10", "lia.gamma:=3"])
    s = resolve({**p, "recognizer.preset": "bus"})
    assert s.engine.query == "car, person" and not s.lia.enabled and s.engine.keyframe_interval == 10
    assert s.lia.gamma == 3.0 and (s.recognizer.budget, s.recognizer.score_threshold) == (10, 0.40)
    assert resolve({"recognizer.preset": "bus", "recognizer.budget": 3}).recognizer.budget == 3
    for bad, word in [({"lia.gamma": "x"}, "lia.gamma"), ({"lia.gama": 1.0}, "did you mean lia.gamma"),
                      ({"recognizer.preset": "ufo"}, "preset"), ({"keyframe_interval": 0}, "keyframe_interval"),
                      ({"lia.rho_min": 5.0}, "rho_min"), ({"recognizer.budget": -1}, "budget")]:
        with pytest.raises(ValueError, match=word):
            resolve(bad)
    with pytest.raises(ValueError, match="name:=value"):
        parse_overrides(["query=car"])
    f = tmp_path / "p.yaml"
    f.write_text("other_node:\n  ros__parameters:\n    query: car\n")
    assert load_params_file(f) == {}  # as rcl: nothing for this node (a fleet file's section for another one)
    f.write_text("/uav1/aerotrack:\n  ros__parameters:\n    keyframe_interval: 7\n")
    assert load_params_file(f, fq_name="/uav1/aerotrack") == {"keyframe_interval": 7}
    assert load_params_file(f, fq_name="/uav2/aerotrack") == {}
    f.write_text("/**:\n  ros__parameters:\n    lia: {t_lost: 3}\n")
    assert load_params_file(f) == {"lia.t_lost": 3}
