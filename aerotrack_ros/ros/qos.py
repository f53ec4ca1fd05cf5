"""QoS profiles from parameters, and the check that explains a silent topic (incompatible QoS)."""

from __future__ import annotations

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}


def profile(reliability: str, depth: int) -> QoSProfile:
    """``reliable``/``best_effort`` and a keep-last depth → QoSProfile (``ValueError`` on bad values)."""
    rel = RELIABILITY.get(str(reliability).lower())
    if rel is None:
        raise ValueError(f"QoS reliability must be one of {', '.join(RELIABILITY)}, got {reliability!r}")
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
        raise ValueError(f"QoS depth must be an integer >= 1, got {depth!r}")
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=rel)


def silent_topic_hint(node: Node, topic: str, ours: QoSProfile, msgtype: str | None = None) -> str:
    """Why a subscription may get nothing: no publisher, a type mismatch or best-effort vs reliable."""
    pubs = node.get_publishers_info_by_topic(topic)
    if not pubs:
        return f"no publisher on {topic}"
    hints = []
    if msgtype is not None:
        other = sorted({p.topic_type for p in pubs if p.topic_type != msgtype})
        if other:
            hints.append(f"publishers offer type {', '.join(other)}, this node expects {msgtype}")
    if ours.reliability == ReliabilityPolicy.RELIABLE:
        be = [p.node_name for p in pubs if p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT]
        if be:
            hints.append(f"QoS incompatible: publisher(s) {', '.join(be)} are best_effort, the subscription is "
                         "reliable; set image_qos.reliability:=best_effort")
    if not hints:
        hints.append(f"{len(pubs)} publisher(s) with compatible QoS, but no message arrived")
    return "; ".join(hints)
