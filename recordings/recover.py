"""recover: rebuild a complete, indexed recording from one whose writer died, or that is damaged.

Every stop whose records are intact is copied, message by message and unchanged (the CDR bytes are not
re-encoded), together with the session facts, attachments, /tf_static and /rosout. The source is read
with every chunk CRC-checked and every damaged stretch skipped (recordings.mcap_scan): a closed file's
summary (schemas, channels, chunk index) stands in for damaged definitions and says where each chunk
begins; without one the scan resynchronises on the next whole record. The report counts exactly what
was kept and lost: stops seen but incomplete, stops missing from a capture run's numbering across a
damaged stretch, and, for a closed file, stops its summary counts that could not be found at all.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from recordings import topics as T
from recordings.mcap_file import McapFileWriter
from recordings.reader import RecordingPart, index_ranges
from recordings.mcap_format import COMPRESSIONS
from recordings.writer import DEFAULT_CHUNK_SIZE, DEFAULT_COMPRESSION, mount_json
from sensors.outputs import atomic_file, check_output


@dataclass
class RecoveryReport:
    """What recover() kept and lost. stops_kept: indices copied; stops_lost: indices left out (the stop
    in progress, damaged ones, and a capture run's stops missing across damage); unknown_lost: more lost
    stops a closed file's summary counts whose index could not be read; messages_dropped: messages of
    lost stops; bytes_dropped: bytes of damaged stretches (a cut-off end included) that were skipped;
    events_kept / events_lost: /rosout events (events_lost counted from a closed file's summary)."""

    source: Path
    target: Path
    was_complete: bool
    stops_kept: list[int]
    stops_lost: list[int]
    messages_dropped: int
    bytes_dropped: int
    unknown_lost: int = 0
    events_kept: int = 0
    events_lost: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def lost(self) -> int:
        """How many stops were lost, whether or not their index is known."""
        return len(self.stops_lost) + self.unknown_lost

    def summary(self) -> str:
        kept = index_ranges(self.stops_kept) or "none"
        lines = [f"recovered {self.source} -> {self.target}",
                 f"  stops kept: {len(self.stops_kept)} ({kept})"]
        if self.was_complete:
            lines.append("  the source was complete; nothing was lost")
            return "\n".join(lines)
        lost = index_ranges(self.stops_lost) or "none"
        unknown = f" and {self.unknown_lost} more whose index cannot be read" if self.unknown_lost else ""
        lines.append(f"  stops lost: {self.lost} ({lost}){unknown}; {self.messages_dropped} message(s) "
                     f"and {self.bytes_dropped} damaged or trailing byte(s) dropped")
        lines.append(f"  events kept: {self.events_kept}" + (f", lost: {self.events_lost}" if self.events_lost else ""))
        lines += [f"  - {p}" for p in self.problems]
        return "\n".join(lines)


def recover(source: str | os.PathLike, target: str | os.PathLike, overwrite: bool = False,
            progress: bool = False) -> RecoveryReport:
    """Write `target`, a complete copy of every intact stop of `source`; return what was kept and lost.
    progress: show a progress bar of the stops copied.

    Raises RecordingError when the source is not a berrysense recording, ValueError (before reading
    anything) when target is the source or exists (unless overwrite), OutputError when writing fails
    (nothing is left under the target's name then).
    """
    source, target = Path(source), Path(target)
    check_output(target, [source], overwrite, "recovered recording")
    part = RecordingPart(source, verify=True)      # every chunk CRC-checked: damaged stops are left out
    try:
        part.scan()
        with atomic_file(target, [source], overwrite, "recovered recording") as tmp:
            _rewrite(part, tmp, progress)
    finally:
        part.close()
    return _report(part, source, target)


def _report(part: RecordingPart, source: Path, target: Path) -> RecoveryReport:
    kept = [s.index for s in part.stops]
    lost = set(part.lost_stops) - set(kept)
    facts = part.metadata.get("session", {})
    if part.file.damage and "run_id" in facts and kept + sorted(lost):
        # A capture run numbers its stops one after another: a gap is a stop lost in the damage.
        first = int(facts["first_stop"]) if facts.get("first_stop", "").isdigit() else min(kept + sorted(lost))
        lost |= set(range(first, max(kept + sorted(lost)) + 1)) - set(kept)
    written = _summary_count(part, T.CAPTURE_STOP)
    unknown = max(0, written - len(kept) - len(lost)) if written is not None else 0
    events = _summary_count(part, T.ROSOUT)
    file = part.file
    bytes_dropped = sum(d.end - d.start for d in file.damage) + (file.size - file.good_end if file.footer else 0)
    return RecoveryReport(source=source, target=target, was_complete=part.complete,
                          stops_kept=kept, stops_lost=sorted(lost), unknown_lost=unknown,
                          messages_dropped=part.lost_messages, bytes_dropped=bytes_dropped,
                          events_kept=len(part.events),
                          events_lost=max(0, events - len(part.events)) if events is not None else 0,
                          problems=list(part.problems))


def _summary_count(part: RecordingPart, topic: str):
    """How many messages on `topic` a closed file's summary says were written (None: no summary)."""
    summary = part.file.summary
    stats = summary.statistics if summary is not None else None
    if stats is None:
        return None
    ids = [cid for cid, ch in summary.channels.items() if ch.topic == topic]
    return sum(stats.channel_message_counts.get(cid, 0) for cid in ids)


def _rewrite(part: RecordingPart, path: Path, progress: bool) -> None:
    facts = part.metadata.get("berrysense", {})
    compression = facts.get("compression", DEFAULT_COMPRESSION)
    compression = compression if compression in COMPRESSIONS else DEFAULT_COMPRESSION
    level = str(facts.get("compression_level", ""))
    source = part.file
    with open(path, "wb") as f:
        w = McapFileWriter(f, profile=source.profile or "ros2", library=f"{source.library} (recovered by berrysense)",
                           compression=compression, level=int(level) if level.lstrip("-").isdigit() else None,
                           chunk_size=DEFAULT_CHUNK_SIZE)
        for name, data in part.metadata.items():
            w.add_metadata(name, _repaired(part, name, data))
        w.add_metadata("recovery", {"source": str(part.path), "recovered": time.strftime(
            "%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "problems": "\n".join(part.problems)})
        for a in source.attachment_records:
            w.add_attachment(a.name, a.media_type, a.data, log_time=a.log_time, create_time=a.create_time)
        schema_ids = {sid: w.add_schema(s.name, s.encoding, s.data) for sid, s in source.schemas.items()}
        channel_ids: dict[int, int] = {}
        stop_ends = {id(s.messages[-1]) for s in part.stops if s.messages}
        refs = part.session_messages + [r for s in part.stops for r in s.messages]
        with tqdm(total=len(part.stops), unit="stop", desc=f"recovering {part.path.name}",
                  disable=not progress) as bar:
            for ref in sorted(refs, key=source.order):
                m = source.message(ref)
                if m.channel_id not in channel_ids:
                    ch = source.channels[m.channel_id]
                    channel_ids[m.channel_id] = w.add_channel(ch.topic, ch.message_encoding,
                                                              schema_ids.get(ch.schema_id, 0), ch.metadata)
                w.add_message(channel_ids[m.channel_id], m.log_time, m.publish_time, m.sequence, [m.data])
                if id(ref) in stop_ends:
                    w.flush()       # keep one stop per flush, as the original writer did
                    bar.update()
        w.finish()
        f.flush()
        os.fsync(f.fileno())


def _repaired(part: RecordingPart, name: str, data: dict) -> dict:
    """A metadata record as the recovered file gets it: JSON the reader could not parse (damaged) is
    written again from what it could read (the session facts' text copy; no mount)."""
    if name == "session_json":
        return {"json": json.dumps(part.session_facts())}
    if name.startswith("camera/"):
        mount = part.mount(name[len("camera/"):])
        return {**data, "mount": mount_json(mount)}
    return data
