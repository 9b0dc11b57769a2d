"""The ML detections the assess stage reads (safety/assessment.ml_footprints): footprints of one
vertex count are converted and checked in one call; the result — arrays and notes — is the
one-by-one conversion's, the oracle below, on valid, ragged and malformed detections (NaN, ±inf,
1-D, 3-column, empty, strings, None). Mutants tried: the batch without its finiteness check, and
without its column check: both fail."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.safety.assessment import ml_footprints


def _oracle(proposal):
    good, bad = [], []
    for k, det in enumerate(proposal.detections or ()):
        try:
            pts = np.asarray(getattr(det, "footprint", det), dtype=np.float64)
            if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 1 or not np.all(np.isfinite(pts)):
                raise ValueError
        except (TypeError, ValueError):
            bad.append(f"detection {k} ignored (malformed footprint)")
            continue
        good.append(pts)
    return good, bad


coord = st.one_of(st.floats(-50, 50), st.sampled_from([math.nan, math.inf, -math.inf]))
vertex = st.tuples(coord, coord)
box4 = st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=4, max_size=4).map(tuple)
odd = st.one_of(
    st.lists(vertex, min_size=1, max_size=6).map(tuple),                 # ragged, maybe non-finite
    st.just(()), st.just((1.0, 2.0)), st.just(((1.0, 2.0, 3.0),)), st.just((("a", 1.0),)), st.just(None),
    st.just(((1.0, 2.0), (3.0, "4"))))
footprint = st.one_of(box4, box4, box4, odd)
detections = st.lists(st.one_of(footprint.map(lambda f: SimpleNamespace(footprint=f)), box4), max_size=8)


def _same(got, want):
    (g_arrays, g_notes), (w_arrays, w_notes) = got, want
    assert g_notes == w_notes
    assert len(g_arrays) == len(w_arrays)
    for a, b in zip(g_arrays, w_arrays):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@settings(max_examples=400, deadline=None)
@given(dets=detections)
def test_ml_footprints_is_the_one_by_one_conversion(dets):
    proposal = SimpleNamespace(detections=tuple(dets))
    _same(ml_footprints(proposal), _oracle(proposal))


def test_the_batch_takes_the_usual_boxes_and_refuses_a_bad_one():
    boxes = [SimpleNamespace(footprint=((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))) for _ in range(3)]
    _same(ml_footprints(SimpleNamespace(detections=tuple(boxes))), _oracle(SimpleNamespace(detections=tuple(boxes))))
    bad = boxes + [SimpleNamespace(footprint=((0.0, 0.0), (math.nan, 0.0), (1.0, 1.0), (0.0, 1.0)))]
    arrays, notes = ml_footprints(SimpleNamespace(detections=tuple(bad)))
    assert len(arrays) == 3 and notes == ["detection 3 ignored (malformed footprint)"]
    assert ml_footprints(SimpleNamespace(detections=None)) == ([], [])
