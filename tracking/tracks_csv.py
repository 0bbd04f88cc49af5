"""``tracks.csv``: the tracker's per-frame output as a plain table that can be replayed.

Columns (a header row first)::

    frame,time_s,head_x,head_y,right_hand_x,right_hand_y,left_hand_x,left_hand_y,turn_deg,nick_deg,
    right_hand_state,left_hand_state,head_state,face_status

- positions are image pixels [px] (x right, y down); ``head_x, head_y`` is the face centre;
- right and left are the PERSON's (the right hand appears on the image's left in a frontal view);
- ``turn_deg`` and ``nick_deg`` are the accumulated head angles [deg] (MPEG-4 head_yaw / head_pitch
  signs: turn > 0 = the person turns to their own left, nick > 0 = head down);
- states are ``tracked``, ``occluded``, ``predicted`` or ``lost``;
- ``face_status`` says what a user should know about the face (:class:`tracking.FaceStatus`): ``ok``,
  ``no_face``, ``too_small``, ``too_dark``, ``at_border``, or ``unchecked`` (tracked by colour alone);
  files written before it existed (12 columns) are read with ``unchecked`` where a head is known and
  ``no_face`` elsewhere;
- a cell is empty when the value is unknown (a LOST hand, no head).

Files are written atomically: to a temporary file in the same folder, then renamed over the target.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from tracking.atomic import atomic_writer
from tracking.exceptions import TracksFormatError
from tracking.observation import FaceStatus, Observation, TargetState, TrackerStatus

__all__ = [
    "TRACKS_HEADER",
    "TrackRow",
    "read_tracks_csv",
    "row_from_observation",
    "write_tracks_csv",
]

TRACKS_HEADER = (
    "frame",
    "time_s",
    "head_x",
    "head_y",
    "right_hand_x",
    "right_hand_y",
    "left_hand_x",
    "left_hand_y",
    "turn_deg",
    "nick_deg",
    "right_hand_state",
    "left_hand_state",
    "head_state",
    "face_status",
)
"""The column names, in order."""

_FLOATS = TRACKS_HEADER[1:10]
_STATES = TRACKS_HEADER[10:13]
_OLD_HEADER = TRACKS_HEADER[:13]


@dataclass(frozen=True)
class TrackRow:
    """One row of ``tracks.csv`` (NaN where the cell is empty).

    Attributes:
        frame: frame index [-].
        time_s: timestamp [s].
        head_x: face centre x [px].
        head_y: face centre y [px].
        right_hand_x: person's right hand x [px].
        right_hand_y: person's right hand y [px].
        left_hand_x: person's left hand x [px].
        left_hand_y: person's left hand y [px].
        turn_deg: accumulated turn [deg].
        nick_deg: accumulated nick [deg].
        right_hand_state: state of the right hand.
        left_hand_state: state of the left hand.
        head_state: state of the head.
        face_status: what is known of the face.
    """

    frame: int
    time_s: float
    head_x: float
    head_y: float
    right_hand_x: float
    right_hand_y: float
    left_hand_x: float
    left_hand_y: float
    turn_deg: float
    nick_deg: float
    right_hand_state: TargetState
    left_hand_state: TargetState
    head_state: TargetState
    face_status: FaceStatus = FaceStatus.NO_FACE


def row_from_observation(obs: Observation) -> TrackRow:
    """The ``tracks.csv`` row of one observation."""
    nan = math.nan
    head_known = obs.status is TrackerStatus.TRACKING and obs.head.state is not TargetState.LOST
    hx, hy = obs.head.face_center_px if head_known else (nan, nan)
    rx, ry = obs.right_hand.point_px if obs.right_hand.is_known else (nan, nan)
    lx, ly = obs.left_hand.point_px if obs.left_hand.is_known else (nan, nan)
    return TrackRow(
        frame=obs.frame_index,
        time_s=obs.timestamp_s,
        head_x=hx,
        head_y=hy,
        right_hand_x=rx,
        right_hand_y=ry,
        left_hand_x=lx,
        left_hand_y=ly,
        turn_deg=obs.turn_deg if head_known else nan,
        nick_deg=obs.nick_deg if head_known else nan,
        right_hand_state=obs.right_hand.state,
        left_hand_state=obs.left_hand.state,
        head_state=obs.head.state if head_known else TargetState.LOST,
        face_status=obs.face_status,
    )


def _cell(value: float, digits: int) -> str:
    return "" if not math.isfinite(value) else f"{value:.{digits}f}"


def write_tracks_csv(path: str | Path, rows: Iterable[Observation | TrackRow]) -> Path:
    """Write observations (or rows) to ``path`` atomically.

    Args:
        path: the ``tracks.csv`` to (over)write; its folder must exist.
        rows: observations or :class:`TrackRow` records, in frame order.

    Returns:
        The path written.
    """
    path = Path(path)
    with atomic_writer(path, newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(TRACKS_HEADER)
        for item in rows:
            row = item if isinstance(item, TrackRow) else row_from_observation(item)
            writer.writerow(
                [
                    row.frame,
                    _cell(row.time_s, 6),
                    *(_cell(getattr(row, name), 2) for name in _FLOATS[1:7]),
                    _cell(row.turn_deg, 3),
                    _cell(row.nick_deg, 3),
                    *(getattr(row, name).value for name in _STATES),
                    row.face_status.value,
                ]
            )
    return path


def _parse_float(text: str, path: Path, line: int, column: str) -> float:
    if text == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise TracksFormatError(path, line, f"column {column!r}: expected a number, got {text!r}") from None


def read_tracks_csv(path: str | Path) -> list[TrackRow]:
    """Read a ``tracks.csv`` written by :func:`write_tracks_csv`.

    Raises:
        TracksFormatError: the header or a cell is not as documented (the message gives the line).
    """
    path = Path(path)
    try:
        fh = path.open(newline="", encoding="utf-8")
    except OSError as err:
        raise TracksFormatError(path, None, f"cannot be read: {err}") from err
    states = {s.value: s for s in TargetState}
    statuses = {s.value: s for s in FaceStatus}
    rows: list[TrackRow] = []
    with fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or tuple(header) not in (TRACKS_HEADER, _OLD_HEADER):
            raise TracksFormatError(path, 1, f"expected the header {','.join(TRACKS_HEADER)}, got {header}")
        columns = tuple(header)
        for line, cells in enumerate(reader, start=2):
            if len(cells) != len(columns):
                raise TracksFormatError(path, line, f"expected {len(columns)} cells, got {len(cells)}")
            record = dict(zip(columns, cells, strict=True))
            try:
                frame = int(record["frame"])
            except ValueError:
                raise TracksFormatError(
                    path, line, f"column 'frame': expected an integer, got {record['frame']!r}"
                ) from None
            values = {name: _parse_float(record[name], path, line, name) for name in _FLOATS}
            parsed = {}
            for name in _STATES:
                if record[name] not in states:
                    raise TracksFormatError(
                        path,
                        line,
                        f"column {name!r}: unknown state {record[name]!r}; valid: {sorted(states)}",
                    )
                parsed[name] = states[record[name]]
            if "face_status" in record:
                if record["face_status"] not in statuses:
                    raise TracksFormatError(
                        path,
                        line,
                        f"column 'face_status': unknown status {record['face_status']!r}; "
                        f"valid: {sorted(statuses)}",
                    )
                status = statuses[record["face_status"]]
            else:  # a file of 12 columns, written before the face detector
                head_known = parsed["head_state"] is not TargetState.LOST
                status = FaceStatus.UNCHECKED if head_known else FaceStatus.NO_FACE
            rows.append(TrackRow(frame, **values, **parsed, face_status=status))  # type: ignore[arg-type]
    return rows
