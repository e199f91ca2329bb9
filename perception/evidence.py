"""The matching-evidence thresholds the obstacle stage's tests share (``perception.obstacles``, the joining
of a face's fragments in ``perception.face_spans``): when a face model agrees with SGBM's readings, how many
of a blob's pixels its cost curve is taken over, and when the images prefer one reading to another."""

from __future__ import annotations

#: an SGBM disparity agrees with a face model when within this many pixels plus this fraction of it
#: (SGBM's own noise and locking: ~0.3 px, more on a slanted face)
FACE_TOL_PX = 0.5
FACE_TOL_FRACTION = 0.05
#: the whole cost curve is taken over at most this many of a blob's pixels (evenly spread): the mean
#: error of a few hundred 3x3 windows is steady to a few hundredths of a grey level
CURVE_MAX_PIXELS = 600
#: a hovering blob whose best other reading is nearer its own than this share of its own reading's
#: margin over a typical disparity repeats its texture (``CostCurve.distinctness``; a ratio of the
#: blob's own costs: on the field tuning seeds 10-29 no box fell below 0.55, 2 % of them below 0.61,
#: while half of the false obstacles, on fences, lattices and walls at the horizon, were under 0.4); the
#: foot test's bound too (``_stands_farther``: how near a reading where the blob's foot stands may come)
DISTINCT_MIN = 0.4
#: the matching evidence for one reading over another: its mean error is at most this share of the
#: other's (a fifth better; an effect size, not a fit).  Used three ways:
#: - a blob's own reading against a typical disparity (``CostCurve.support``): a blob the images do not
#:   support so (noise or compression blocks matched in a flat sky, grass texture matched at random) is
#:   a mismatch, unless its silhouette edges placed it (a flat face's evidence is at its edges only).  On
#:   the field tuning seeds 0-29 no box standing on the lawn was above 0.65, a third of the false
#:   obstacles were; the one box above 0.8 (a flat face) has its edges;
#: - a hovering blob's contact gap (``contact_gap``) that the ground's disparity, row by row, matches so
#:   much better than the blob's shows the ground through where its foot would be
#:   (``_ground_shows_through``): a mismatch.  A face's own foot, or something nearer in front, matches
#:   the blob's reading at least as well (ratio 1 or above); a gap too flat to tell stays near 1.  On the
#:   tuning seeds the hovering boxes' ratios were 0.84 and up, a sixth of the hovering false obstacles'
#:   under 0.8;
#: - the span between two fragments against a typical offset and the ground behind it
#:   (``span_matches_pair``)
EVIDENCE_RATIO = 0.8
