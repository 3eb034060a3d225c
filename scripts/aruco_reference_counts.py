#!/usr/bin/env python3
"""A stronger reference count for the Kalibr AprilGrid photos: OpenCV's aruco
(DICT_APRILTAG_36h11, 2 border bits) with its default parameters, and the union
of the tag ids it finds on the photo upsampled 1.5x, 2x and 3x (bicubic), each
with the default and with loosened parameters (polygon accuracy 0.08, minimum
perimeter 0.01, threshold windows to 53 px, error correction 0.6, 8 px per
cell). Issue 25 asks for our count within 1 of a reference detector's; this
prints the reference for the photos whose source states no count.

  /usr/bin/python3 scripts/aruco_reference_counts.py [tests/capture/data/aprilgrid]

Compare with the "ours" column of AprilGridPhotos.TagsAndCornersAgainstAruco
(build/tests/test_capture --gtest_filter=AprilGridPhotos.*)."""
import glob
import os
import sys

import cv2

folder = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", "tests/capture/data/aprilgrid")
dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
LOOSE = dict(polygonalApproxAccuracyRate=0.08, minMarkerPerimeterRate=0.01, adaptiveThreshWinSizeMax=53,
             errorCorrectionRate=0.6, perspectiveRemovePixelPerCell=8)


def ids(grey, **params):
    p = cv2.aruco.DetectorParameters_create()
    p.markerBorderBits = 2
    for k, v in params.items():
        setattr(p, k, v)
    _, found, _ = cv2.aruco.detectMarkers(grey, dictionary, parameters=p)
    return set() if found is None else {int(i) for i in found.ravel()}


paths = sorted(glob.glob(os.path.join(folder, "*.jpg")))
if not paths:
    sys.exit(f"{folder}: no .jpg photos")
print(f"{'photo':32s} {'aruco':>5s} {'aruco, upsampled + loosened (union)':>36s}")
for path in paths:
    grey = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if grey is None:
        sys.exit(f"{path}: cannot be read as an image")
    default = ids(grey)
    union = set(default)
    for scale in (1.5, 2.0, 3.0):
        up = cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
        union |= ids(up) | ids(up, **LOOSE)
    print(f"{os.path.basename(path):32s} {len(default):5d} {len(union):36d}")
