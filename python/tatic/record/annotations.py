"""Labels of a recorded session, which has no ground truth: where they come from.

Two sources, never mixed in one dataset:

- an annotations file (`--labels FILE.csv`): a person's operator per contact, by time;
- the daemon's own decisions (`--labels daemon`): the recorded intent stream's commits (or the
  revision that replaced one), marked `label_source = "daemon"`: what the daemon decided, not
  what the person meant.

Annotations file: CSV, `#` comments and blank lines ignored, a header line first:

    t_start,t_end,operator[,target]
    1.83,2.57,guide
    17.97,18.72,switch,1

Times are seconds on the robot's clock, the `stamp` of the recorded state (`{prefix}/state/json`
`.stamp`, the intent events' `stamp`); `t_start` is the first instant of the push, `t_end` its
release. `operator` is one of tatic.taxonomy.OPERATORS (any case); `target` (Switch only) is
the candidate the person chose, 0 or 1 (g0, g1 of the planner at the onset); empty when
unknown. Contacts must not overlap. Resume taps after a Stop are not contacts to annotate.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tatic.errors import TaticError
from tatic.taxonomy import OPERATORS, SWITCH

HEADER = ("t_start", "t_end", "operator")
HEADER_TARGET = (*HEADER, "target")


@dataclass(frozen=True)
class Label:
    """One labelled contact: [t_start, t_end) on the robot's clock."""

    t_start: float
    t_end: float
    operator: int  # index into OPERATORS
    target: int = -1  # Switch's candidate (0, 1); -1 unknown or not a Switch
    where: str = ""  # file:line, or the daemon event it came from
    extra: dict[str, Any] = field(default_factory=dict)  # stored as the episode's attrs


def read_annotations(path: str | Path) -> list[Label]:
    """The annotations file's contacts, in time order; TaticError naming file:line on any
    malformed line."""
    p = Path(path)
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise TaticError(f"cannot read annotations {p}: {getattr(exc, 'strerror', exc)}") \
            from None
    rows = [(n, line) for n, line in enumerate(text.splitlines(), 1)
            if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        raise TaticError(f"{p}: empty; expected a header '{','.join(HEADER)}[,target]' and "
                         "one line per contact")
    n0, head = rows[0]
    cols = tuple(c.strip().lower() for c in next(csv.reader([head])))
    if cols not in (HEADER, HEADER_TARGET):
        raise TaticError(f"{p}:{n0}: header is {','.join(cols)!r}; expected "
                         f"'{','.join(HEADER)}' or '{','.join(HEADER_TARGET)}'")
    out: list[Label] = []
    for n, line in rows[1:]:
        where = f"{p}:{n}"
        cells = [c.strip() for c in next(csv.reader([line]))]
        if len(cells) == len(HEADER) and len(cols) == len(HEADER_TARGET):
            cells.append("")  # an empty trailing target may be left off
        if len(cells) != len(cols):
            raise TaticError(f"{where}: {len(cells)} fields, the header has {len(cols)}")
        t0, t1 = (_time(where, name, c) for name, c in zip(HEADER[:2], cells[:2], strict=True))
        if not t1 > t0:
            raise TaticError(f"{where}: t_end {t1} is not after t_start {t0}")
        name = cells[2].lower()
        if name not in OPERATORS:
            raise TaticError(f"{where}: operator {cells[2]!r} is not one of "
                             f"{', '.join(OPERATORS)}")
        op = OPERATORS.index(name)
        target = -1
        tcell = cells[3] if len(cells) > 3 else ""
        if tcell:
            if op != SWITCH:
                raise TaticError(f"{where}: a target is given for {name}; only switch has one")
            if tcell not in ("0", "1"):
                raise TaticError(f"{where}: target {tcell!r} must be 0 or 1 (the planner's "
                                 "candidate g0 or g1 at the onset)")
            target = int(tcell)
        out.append(Label(t0, t1, op, target, where, {"annotation_line": n}))
    if not out:
        raise TaticError(f"{p}: a header but no contacts")
    out.sort(key=lambda lb: lb.t_start)
    for a, b in zip(out, out[1:], strict=False):
        if b.t_start < a.t_end:
            raise TaticError(f"{b.where}: contact [{b.t_start}, {b.t_end}) overlaps "
                             f"[{a.t_start}, {a.t_end}) of {a.where}")
    return out


def _time(where: str, name: str, cell: str) -> float:
    try:
        v = float(cell)
    except ValueError:
        raise TaticError(f"{where}: {name} {cell!r} is not a number (seconds on the "
                         "robot's clock)") from None
    if not math.isfinite(v):
        raise TaticError(f"{where}: {name} {cell!r} is not finite")
    return v


def daemon_labels(events: list[dict[str, Any]], t_last: float
                  ) -> tuple[list[Label], list[dict[str, Any]]]:
    """The daemon's decisions as labels: per contact episode of the recorded intent stream
    (events sharing `onset_stamp`), the operator it committed, or the one a revision replaced
    it with (its final decision). The contact spans the daemon's detected onset
    (`onset_stamp`) to its `release` event (the end of the recording if none came). Episodes
    the daemon left uncertain have no label; they are returned apart."""
    by_onset: dict[float, dict[str, Any]] = {}
    order: list[float] = []
    for ev in events:
        onset = ev.get("onset_stamp")
        phase = ev.get("phase")
        if onset is None or phase not in ("commit", "revise", "release", "uncertain"):
            continue  # resume (the taps after a Stop) and anything outside an episode
        onset = float(onset)
        if onset not in by_onset:
            by_onset[onset] = {}
            order.append(onset)
        ep = by_onset[onset]
        if phase == "commit":
            ep["commit"] = ev
        elif phase == "revise":
            ep["final"] = ev
        elif phase == "release":
            ep["release"] = ev
        else:
            ep["uncertain"] = ev
    labels: list[Label] = []
    skipped: list[dict[str, Any]] = []
    for onset in sorted(order):
        ep = by_onset[onset]
        t_end = float(ep["release"]["stamp"]) if "release" in ep else float(t_last)
        commit = ep.get("commit")
        if commit is None:
            skipped.append({"t_start": onset, "t_end": t_end,
                            "why": "the daemon did not commit (uncertain)"})
            continue
        final = ep.get("final", commit)
        op = OPERATORS.index(str(final["operator"]))
        tgt = (final.get("params") or {}).get("target")
        target = int(tgt) if op == SWITCH and tgt in (0, 1) else -1
        extra = {"daemon_commit_seq": int(commit["seq"]),
                 "daemon_commit_stamp": float(commit["stamp"]),
                 "daemon_commit_operator": str(commit["operator"]),
                 "daemon_confidence": float(final.get("confidence", math.nan)),
                 "daemon_revised": int("final" in ep),
                 "daemon_released": int("release" in ep)}
        labels.append(Label(onset, t_end, op, target, f"intent event seq {commit['seq']}",
                            extra))
    return labels, skipped
