"""image_transport's naming rule for the image input, shared by the node and replay (CONTRACTS §9).

``image_topic`` is the image_transport *base* topic:

- ``raw``: ``sensor_msgs/Image`` on ``<image_topic>``;
- ``compressed``: ``sensor_msgs/CompressedImage`` on ``<image_topic>/compressed``;
- ``auto``: ``<image_topic>`` itself, read as CompressedImage when its name ends in ``/compressed`` or it is
  advertised (live) / recorded (bag) as CompressedImage, else as Image.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from aerotrack_ros.bag.names import COMPRESSED_TYPE, IMAGE_TYPE, IMAGE_TYPES

TRANSPORTS = ("auto", "raw", "compressed")


def image_input(topic: str, transport: str, offered: Iterable[str] = ()) -> tuple[str, str]:
    """(topic name to subscribe to, message type) for base topic ``topic``; ``offered``: the types
    that topic is advertised or recorded with (``auto`` only)."""
    t = str(transport).lower()
    if t not in TRANSPORTS:
        raise ValueError(f"image_transport must be one of {', '.join(TRANSPORTS)}, got {transport!r}")
    if t == "compressed":
        return f"{topic.rstrip('/')}/compressed", COMPRESSED_TYPE
    if t == "raw":
        return topic, IMAGE_TYPE
    offered = set(offered)
    compressed = topic.endswith("/compressed") or (COMPRESSED_TYPE in offered and IMAGE_TYPE not in offered)
    return topic, COMPRESSED_TYPE if compressed else IMAGE_TYPE


def recorded_image_topic(topics: Mapping[str, str], base: str, transport: str) -> str | None:
    """The recorded topic replay reads for base topic ``base`` (resolved), by the same rule as the node;
    ``auto`` also takes ``<base>/compressed`` when ``base`` itself was not recorded. None: not in the bag.

    ``ValueError`` when the recorded type contradicts a forced transport (the node would receive nothing)."""
    name, msgtype = image_input(base, transport, [topics[base]] if base in topics else [])
    candidates = [name] + ([f"{base.rstrip('/')}/compressed"] if str(transport).lower() == "auto" else [])
    for cand in candidates:
        recorded = topics.get(cand)
        if recorded is None:
            continue
        if str(transport).lower() != "auto" and recorded != msgtype:
            raise ValueError(f"image topic {cand!r} is recorded as {recorded}, but image_transport "
                             f"{transport} reads {msgtype} there; set -p image_transport:=auto")
        if recorded in IMAGE_TYPES:
            return cand
    return None
