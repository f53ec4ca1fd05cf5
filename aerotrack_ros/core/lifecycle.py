"""The engine's per-frame lifecycle report (``FrameResult.tracks``): read-only views of LIA."""

from __future__ import annotations

from aerotrack_ros.core.lia import LIA
from aerotrack_ros.core.types import Instance, TrackState, TrackStatus

Last = dict[int, tuple[str, float, tuple, int, int]]  # per id its last instance: label, score, box, seen, frame
Reported = dict[int, tuple[TrackState, int]]  # per id what the previous frame reported: state, segments since seen


def lifecycle_report(lia: LIA, instances: list[Instance], i: int, last: Last, prev: Reported
                     ) -> tuple[list[TrackStatus], Reported]:
    """The bank's tracks (and the ids of the current segment, LIA disabled) with their lifecycle
    state, plus ENDED once for every id reported on the previous frame that is gone (read-only
    views of LIA: its association is untouched)."""
    for inst in instances:
        last[inst.global_id] = (inst.label, inst.score, inst.box, inst.frames_seen, i)
    bank = lia.bank()
    in_segment = lia.segment_ids
    new_ids = lia.new_ids
    visible = {inst.global_id for inst in instances}
    reported: Reported = {}
    out: list[TrackStatus] = []
    for gid in sorted(bank.keys() | in_segment):
        if gid not in last:  # defensive: every id had an instance when it was issued
            continue
        if gid in new_ids:
            state, since = TrackState.NEW, 0
        elif gid in in_segment:
            was = prev.get(gid)
            state, since = (TrackState.RECOVERED if was and was[0] == TrackState.LOST else TrackState.ACTIVE), 0
        else:
            state, since = TrackState.LOST, bank[gid][1] + 1 if gid in bank else 1
        label, score, box, seen, frame = last[gid]
        out.append(TrackStatus(gid, state, label, score, bank[gid][0] if gid in bank else box, seen, since,
                               frame, gid in visible))
        reported[gid] = (state, since)
    ended = sorted(prev.keys() - reported.keys())
    for gid in ended:
        label, score, box, seen, frame = last.pop(gid)
        out.append(TrackStatus(gid, TrackState.ENDED, label, score, box, seen, prev[gid][1] + 1, frame, False))
    if ended:
        out.sort(key=lambda t: t.global_id)
    return out, reported
