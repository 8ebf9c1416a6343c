"""MediaPipe face-mesh indices of MPEG-4 feature points (the names of the head model's
``feature_points``). "Left" and "right" are the person's: MPEG-4's left eye is on the
image's right. The pupils 3.5 and 3.6 are the iris network's centres, not mesh points."""

from __future__ import annotations

MESH_FEATURE_POINTS: dict[str, int] = {
    "2.1": 152,  # bottom of the chin
    "2.2": 13,  # inner upper lip, middle
    "2.3": 14,  # inner lower lip, middle
    "2.4": 308,  # inner lip contour, left corner
    "2.5": 78,  # inner lip contour, right corner
    "2.6": 311,  # inner upper lip, left of the middle
    "2.7": 81,  # inner upper lip, right of the middle
    "2.8": 402,  # inner lower lip, left of the middle
    "2.9": 178,  # inner lower lip, right of the middle
    "2.10": 175,  # chin boss, above the bottom of the chin
    "3.1": 386,  # left upper eyelid, middle
    "3.2": 159,  # right upper eyelid, middle
    "3.3": 374,  # left lower eyelid, middle
    "3.4": 145,  # right lower eyelid, middle
    "3.7": 263,  # left eye, outer corner
    "3.8": 33,  # right eye, outer corner
    "3.11": 362,  # left eye, inner corner
    "3.12": 133,  # right eye, inner corner
    "4.1": 285,  # left eyebrow, inner end
    "4.2": 55,  # right eyebrow, inner end
    "4.3": 282,  # left eyebrow, middle
    "4.4": 52,  # right eyebrow, middle
    "4.5": 276,  # left eyebrow, outer end
    "4.6": 46,  # right eyebrow, outer end
    "5.1": 427,  # left cheek
    "5.2": 207,  # right cheek
    "8.1": 0,  # outer upper lip, middle
    "8.2": 17,  # outer lower lip, middle
    "8.3": 291,  # outer lip contour, left corner
    "8.4": 61,  # outer lip contour, right corner
    "8.5": 269,  # outer upper lip, left of the middle
    "8.6": 39,  # outer upper lip, right of the middle
    "8.7": 314,  # outer lower lip, left of the middle
    "8.8": 181,  # outer lower lip, right of the middle
    "9.1": 294,  # left nostril wing
    "9.2": 64,  # right nostril wing
    "9.3": 1,  # nose tip
    "9.15": 2,  # bottom of the nose, between the nostrils
}
