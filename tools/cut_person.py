"""Cut a person out of a photograph with OpenCV's GrabCut, for the photo billboards of the pedestrian tests.

    .venv/bin/python tools/cut_person.py PHOTO X Y W H OUT.png [--iterations N]

The rectangle (x, y, w, h) holds the person, head to shoes; GrabCut separates them from the rest of it.
The result is a BGRA PNG cropped to the person (alpha 255 on them, 0 elsewhere; the largest connected
part of the mask, holes filled). Used to make tests/data/people/*.png (see tests/data/PROVENANCE.md).
"""

from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np

Rect = tuple[int, int, int, int]


def cut_out(
    bgr: np.ndarray, rect: Rect, sure: list[Rect] | None = None, not_person: list[Rect] | None = None,
    iterations: int = 8,
) -> np.ndarray:
    """The BGRA cut-out of the person inside ``rect`` of ``bgr``; ``sure``: rectangles surely on the person
    (default: a thin strip down the middle of ``rect``); ``not_person``: rectangles surely not on them."""
    # the hand-placed mask: the rectangle is probably background, an ellipse inside it probably the
    # person, and ``sure`` (default a thin strip down its middle) surely the person; GrabCut from
    # the rectangle alone loses grayscale photos (the colour models cannot tell the two apart)
    x, y, w, h = rect
    mask = np.full(bgr.shape[:2], cv2.GC_BGD, np.uint8)
    mask[y : y + h, x : x + w] = cv2.GC_PR_BGD
    cv2.ellipse(mask, (x + w // 2, y + h // 2), (w // 3, int(h * 0.45)), 0, 0, 360, cv2.GC_PR_FGD, cv2.FILLED)
    half = max(1, w // 16)
    for sx, sy, sw, sh in sure or [(x + w // 2 - half, y + int(0.15 * h), 2 * half, int(0.7 * h))]:
        mask[sy : sy + sh, sx : sx + sw] = cv2.GC_FGD
    for nx, ny, nw, nh in not_person or []:
        mask[ny : ny + nh, nx : nx + nw] = cv2.GC_BGD
    bg, fg = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.grabCut(bgr, mask, rect, bg, fg, iterations, cv2.GC_INIT_WITH_MASK)
    person = np.isin(mask, (cv2.GC_FGD, cv2.GC_PR_FGD)).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(person, connectivity=8)
    if n <= 1:
        raise ValueError(f"no person found in rectangle {rect}")
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    person = (labels == largest).astype(np.uint8)
    contours, _ = cv2.findContours(person, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    filled = np.zeros_like(person)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    x, y, w, h = cv2.boundingRect(filled)
    bgra = cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA)
    bgra[:, :, 3] = filled * 255
    return bgra[y : y + h, x : x + w]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("photo")
    ap.add_argument("rect", nargs=4, type=int, metavar=("X", "Y", "W", "H"))
    ap.add_argument("out")
    ap.add_argument("--sure", nargs=4, type=int, action="append", metavar=("X", "Y", "W", "H"),
                    help="a rectangle surely on the person (repeatable; default a strip down the middle)")
    ap.add_argument("--not", dest="not_person", nargs=4, type=int, action="append", metavar=("X", "Y", "W", "H"),
                    help="a rectangle surely not on the person (repeatable)")
    ap.add_argument("--iterations", type=int, default=8)
    args = ap.parse_args(argv)
    img = cv2.imread(args.photo, cv2.IMREAD_COLOR)
    if img is None:
        print(f"{args.photo}: cannot read the photo", file=sys.stderr)
        return 2
    x, y, w, h = args.rect
    try:
        out = cut_out(img, (x, y, w, h), [tuple(r) for r in args.sure or []],
                      [tuple(r) for r in args.not_person or []], args.iterations)
    except ValueError as exc:
        print(f"{args.photo}: {exc}", file=sys.stderr)
        return 2
    cv2.imwrite(args.out, out)
    print(f"{args.out}: {out.shape[1]}x{out.shape[0]} px")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
