"""Where the Recognizer runs is decided once, in build_pipeline, and handed to the engine."""

from __future__ import annotations

import pytest

from aerotrack_ros.core.detections_calls import DetectionsCalls
from aerotrack_ros.core.recognizer_calls import InlineCalls, ThreadedCalls
from aerotrack_ros.pipeline import build_pipeline


class _Model:
    """A model-like Recognizer (no ``decided``): what a threaded model back-end is."""

    def detect(self, image: object, phrases: list[str], stamp: int) -> list:
        return []


@pytest.mark.parametrize(("params", "live", "model", "expect"), [
    ({}, False, False, InlineCalls),  # replay / Python API: detections inline (the paper's schedule)
    ({}, True, False, DetectionsCalls),  # the node: a late detector never holds frames up
    ({"recognizer.threaded": "false"}, True, False, InlineCalls),
    ({"recognizer.threaded": "true"}, False, False, ThreadedCalls),
    ({}, False, True, ThreadedCalls),  # auto: a model back-end runs in a worker thread
    ({}, True, True, ThreadedCalls),
    ({"recognizer.threaded": "false"}, False, True, InlineCalls),
])
def test_build_pipeline_picks_the_recognizer_calls_once(params: dict, live: bool, model: bool, expect: type) -> None:
    settings = {"query": "car", "recognizer.timeout_s": 2.5, **params}
    if model:  # a model back-end by name (not loaded: the test double stands in for it)
        settings["recognizer.backend"] = "owlv2"
    pipe = build_pipeline(settings, recognizer=_Model() if model else None, live=live)
    calls = pipe.engine.calls
    assert type(calls) is expect
    assert calls.timeout_s == 2.5
    if expect is not DetectionsCalls:
        assert calls.recognizer is pipe.recognizer
    else:
        assert calls.inner is pipe.recognizer
    pipe.engine.finish()


def test_explicit_threaded_wins_over_the_parameter() -> None:
    pipe = build_pipeline({"query": "car", "recognizer.threaded": "true"}, threaded=False, live=True)
    assert type(pipe.engine.calls) is InlineCalls
