"""The live node's /diagnostics and watchdog (:class:`NodeDiagnostics`, a part of ``AeroTrackNode``), and the
process figures it reports (its counters are ``frame_counters.FrameCounters``)."""

from __future__ import annotations

import os
import time

from aerotrack_ros.messages import DIAGNOSTICS_TYPE
from aerotrack_ros.ros.msgtypes import AEROTRACK_DETECTIONS, VISION_DETECTIONS
from aerotrack_ros.ros.qos import silent_topic_hint

_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


def rss_bytes() -> int:
    """Current resident set size of this process (Linux /proc; 0 where unavailable)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * _PAGE
    except (OSError, IndexError, ValueError):
        return 0


class NodeDiagnostics:
    """The node's timers: the watchdog (silent image topic, input type following) and /diagnostics."""

    def _on_watchdog(self) -> None:
        if self.worker is None:
            return
        self._follow_image_type()
        limit = float(self.value("no_image_warn_s"))
        last = self.counters.last_image_mono or self._activated_mono
        if limit > 0 and time.monotonic() - last > limit:
            topic = self._subs[0].topic_name if self._subs else self.value("image_topic")
            hint = silent_topic_hint(self, topic, self._image_qos, self._image_msgtype)
            self.warn_throttled("noimage", f"no image on {topic} for {time.monotonic() - last:.0f} s: {hint}")
        if self.pipeline is not None and self.pipeline.settings.recognizer_backend == "detections":
            self._follow_detections_type()
            if self._det_type == AEROTRACK_DETECTIONS:
                advertised = dict(self.get_topic_names_and_types()).get(self._det_topic, [])
                if VISION_DETECTIONS in advertised:
                    self.warn_throttled("vision", (
                        f"{self._det_topic} is published as {VISION_DETECTIONS}, but the vision_msgs interface "
                        f"package is not installed, so this node cannot subscribe to it; publish "
                        f"{AEROTRACK_DETECTIONS} instead (aerotrack-play converts), or install vision_msgs"))


    def diagnostics_values(self) -> dict[str, object]:
        with self._lock:
            # images come in stamp order: a detection stamp older than the newest image never matches
            newest = max(self._image_stamps) if self._image_stamps else None
            stale = [s for s in self._det_pending if newest is not None and s + self._det_tol_ns < newest]
            for s in stale:
                del self._det_pending[s]
        for _ in stale:
            self.counters.skip_input("detections_unknown_stamp")
        proc = self.processor
        vals = proc.diagnostic_values() if proc is not None else self.counters.totals()
        vals.update(self.counters.rates())
        w = self.worker
        eng = proc.engine if proc is not None else None
        vals.update({
            "state": "active" if w is not None else ("inactive" if self.pipeline is not None else "unconfigured"),
            "queue_depth": w.queue_depth if w else 0,
            "queue_size": int(self.value("queue_size")),
            "rss_mb": round(rss_bytes() / 2**20, 1),
        })
        if eng is not None:
            vals["recognizer_latency_ms"] = round(1e3 * eng.stats.last_recognizer_latency_s, 2)
        if self.last_error:
            vals["error"] = self.last_error
        return vals


    def _on_diagnostics(self) -> None:
        vals = self.diagnostics_values()
        new = int(vals["new_problems"])  # since the previous report (FrameCounters.rates)
        name = f"{self.get_fully_qualified_name()}: pipeline"
        hw = str(self.value("hardware_id")) or self.get_fully_qualified_name()
        stamp = self.get_clock().now().nanoseconds
        if self.processor is not None:
            data = self.processor.diagnostics_message(stamp, name, hw, vals, new)
            level, message = self.processor.health(new)
        else:
            level, message = (2, f"not configured: {self.last_error}") if self.last_error else (0, "not active")
            data = self.factory.serialize(self.factory.diagnostics(stamp, name, level, message, vals, hw),
                                          DIAGNOSTICS_TYPE)
        if level >= 2:
            self.warn_throttled("health", f"diagnostics ERROR: {message}", error=True)
        self._diag_pub.publish(data)
