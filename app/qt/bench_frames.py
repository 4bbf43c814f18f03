"""One drag frame's path through the live loop, stage by stage, for :mod:`app.qt.bench`.

Each drawn frame is stamped at every hand-over (:data:`STAGES`): the mouse event, the request
built, the worker picking it up, the solve and the render done, the result sent, the GUI
thread's slot and the model's subscribers, the paint started and done.
"""
from __future__ import annotations

import math
import statistics

__all__ = ["STAGES", "frame_stages", "first_paints", "percentile"]


def percentile(values, q):
    if not values:
        return math.nan
    v = sorted(values)
    k = (len(v) - 1) * q
    lo, hi = math.floor(k), math.ceil(k)
    return v[lo] + (v[hi] - v[lo]) * (k - lo)


#: the stages of one drag frame's path, in order: (name, from stamp, to stamp); the stamps are
#: named in :func:`_frame_stages`
STAGES = (
    ("event -> request", "event", "submitted"),
    ("request -> worker picks up", "submitted", "picked"),
    ("solve", "picked", "solved"),
    ("render", "solved", "rendered"),
    ("QImage + emit", "rendered", "emitted"),
    ("emit -> GUI slot", "emitted", "received"),
    ("model update (subscribers)", "received", "updated"),
    ("updated -> paint starts", "updated", "paint_start"),
    ("paint", "paint_start", "paint_end"),
    ("event -> paint done", "event", "paint_end"),
)


def frame_stages(results, event_at: dict, model_set: dict, paints: list, paint_ms: list) -> dict:
    """Median duration (ms) of each of :data:`STAGES` over the drag frames that were drawn, and
    the mean (key ``"<stage> (mean)"``: the means of the steps add up to the whole).

    ``results``: the SolveResults shown; ``event_at``: request id -> time of the mouse event
    that made it; ``model_set``: request id -> (slot entered, model subscribers done);
    ``paints``: (end of paint, request id drawn) with ``paint_ms`` their durations.
    """
    rows = []
    for r in results:
        rid = r.request_id
        if rid not in event_at or rid not in model_set:
            continue
        k = next((i for i, (t, drawn) in enumerate(paints) if drawn >= rid and t >= model_set[rid][1]), None)
        if k is None:
            continue
        stamps = {"event": event_at[rid], "submitted": r.submitted_at, "picked": r.picked_at, "solved": r.solved_at,
                  "rendered": r.finished_at, "emitted": r.emitted_at, "received": model_set[rid][0],
                  "updated": model_set[rid][1], "paint_end": paints[k][0],
                  "paint_start": paints[k][0] - paint_ms[k] / 1e3}
        if not all(stamps.values()):
            continue
        rows.append({name: (stamps[b] - stamps[a]) * 1e3 for name, a, b in STAGES})
    out = {name: statistics.median(row[name] for row in rows) if rows else math.nan for name, _, _ in STAGES}
    out.update({f"{name} (mean)": statistics.fmean(row[name] for row in rows) if rows else math.nan
                for name, _, _ in STAGES})
    out["_ages"] = [row["event -> paint done"] for row in rows]
    return out


def first_paints(paints: list) -> list:
    """(end of paint, request id) of the first paint of each request id drawn."""
    seen, out = set(), []
    for t, rid in paints:
        if rid not in seen and rid >= 0:
            seen.add(rid)
            out.append((t, rid))
    return out


