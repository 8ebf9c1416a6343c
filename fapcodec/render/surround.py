"""What a real video's decoder shows around the rendered face: frame 0's picture moved
with the head, and the seam between the two blended.

Frame 0 shows the person as well as the room. Shown still behind a head that moves, it
shows the person's face a second time where the head was, with hair, ears and neck left
behind. So frame 0 is warped by a smooth motion field that the model drives: the motion
of the head's outline. The head's rigid part (its skin above the nose tip, which only the
brows' FAPs move, and little) is a ball to its outline: the outline moves with the
projection of its centre and scales with its distance, and turns with the head's roll
(the rotation of the part's projected points). A nod or a turn slides the face across
the head, but hardly moves the outline, hair or ears; a motion of the projected surface
would drag them along. That motion is followed fully on and near the head, and less and
less farther out (the stream's reach), so the far background stays put and the
shoulders follow damped. Frame 0's face moves under the rendered one, so no pixel of it
shows where the head no longer is.

The field is a function of the rendered vertices and the reach alone: the encoder's
analysis, which renders with the same ``Renderer`` at the default reach, sees the
decoder's picture exactly inside the head's silhouette, where its rows lie, and exactly
everywhere in a stream without a reach of its own (``fapcodec.pipeline.surround_reach``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import cv2
import numpy as np

from fapcodec.camera import Camera
from fapcodec.model.assets import HeadModel

if TYPE_CHECKING:
    from fapcodec.render.appearance import Photo


@dataclass(frozen=True)
class Reach:
    """How far out frame 0's picture follows the head, in radii of the ellipse that holds
    the head's projected skin in frame 0 (2 standard deviations of its vertices along each
    principal axis): fully out to ``followed``, where hair and ears lie, then less and less
    (a smoothstep) to nothing ``falloff`` farther, so the background beyond stays put. The
    best reach is the person's and the room's (long hair wants it long, a detailed wall
    near a large face short), so the encoder measures it on the clip and the stream carries
    it (docs/FORMAT.md, ``SURR``).

    Below the head the neck and shoulders turn and nod less than the head, so ``below``
    shortens the reach there: beyond the ellipse (radius 1) a point's radius counts ``1 +
    below * s`` times, with ``s`` the sine of its angle below the horizontal through the
    ellipse's centre (0 above it), so frame 0's face within it follows fully at any reach.

    With ``clears_frame0_head`` (every reach a stream carries), a pixel follows as fully as
    the nearer to the head of where it came from and where it is, so that where the head
    has moved away from, frame 0's head moves away too, and a short reach never leaves
    frame 0's face beside the rendered one."""

    followed: float = 1.35
    falloff: float = 1.0
    below: float = 0.0
    clears_frame0_head: bool = field(default=False, kw_only=True)


# what a stream without a SURR chunk shows (the reaches a stream may carry:
# fapcodec.coding.surround_chunk)
DEFAULT_REACH = Reach()
# below this many pixels of motion anywhere in the picture, frame 0 is shown as decoded
STILL_PIXELS = 0.01
# the following falls off over half a head or more (tens of pixels): sampled on
# a grid this coarse and interpolated, it is as smooth as computed at every pixel
FIELD_STRIDE = 8
# covered pixels nearer than this to the silhouette are blended with the warped surround,
# weighted by their distance; pixels this far or farther inside are the render alone (the
# analysis trusts only pixels at least EDGE_MARGIN + 1 inside: fapcodec.analysis.system)
SEAM_BLEND_PIXELS = 3.0


def skin_vertices(model: HeadModel) -> np.ndarray:
    """Rendered vertices of the head's skin: where it is in frame 0 is the head's region."""
    skin = model.object_names.index("skin")
    return np.unique(model.basis.triangles[model.rendered_object == skin])


def rigid_vertices(model: HeadModel) -> np.ndarray:
    """Rendered vertices of the head's rigid part: the skin above the nose tip."""
    skin = skin_vertices(model)
    nose_tip_height = model.control_points[model.feature_points["9.3"], 1]
    return skin[model.neutral_vertices[skin, 1] > nose_tip_height]


class Surround:
    """Frame 0 (``backdrop``) moved with the head: ``anchors`` are the rigid part's
    rendered vertices and ``anchors_at_frame0`` their camera-frame positions in frame 0
    (seen by ``camera``); ``head_at_frame0`` are the pixels of the whole head's skin in
    frame 0."""

    def __init__(
        self,
        backdrop: np.ndarray,
        camera: Camera,
        anchors: np.ndarray,
        anchors_at_frame0: np.ndarray,
        head_at_frame0: np.ndarray,
        reach: Reach = DEFAULT_REACH,
    ):
        self.reach = reach
        self.backdrop = np.asarray(backdrop, np.float32)
        self.camera = camera
        self.anchors = anchors
        self.centre0 = np.asarray(anchors_at_frame0, np.float64).mean(axis=0)
        self.frame0 = camera.project(anchors_at_frame0)
        height, width = backdrop.shape[:2]
        head = np.asarray(head_at_frame0, np.float64)
        centre = head.mean(axis=0)
        values, vectors = np.linalg.eigh(np.cov((head - centre).T))
        # x -> coordinates in which the head's ellipse is the unit circle
        self._centre = centre
        self._to_unit = (vectors / (2.0 * np.sqrt(np.maximum(values, 1e-9)))).T
        rows, columns = np.mgrid[0:height, 0:width].astype(np.float32)
        self._x, self._y = columns, rows
        # the following is smooth: evaluated on every FIELD_STRIDE-th pixel, interpolated
        self._coarse = np.stack(
            np.meshgrid(
                np.linspace(0, width - 1, _coarse_count(width)),
                np.linspace(0, height - 1, _coarse_count(height)),
            ),
            -1,
        )
        self._size = (width, height)
        # each coarse point's radius in the head's ellipse where it is, and how far below
        self._radius, self._below = self._radius_below(self._coarse)
        # the affine fit's design matrix: [x, y, 1] of the anchors in frame 0
        self._design = np.column_stack([self.frame0, np.ones(len(self.frame0))])

    def _radius_below(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each point's radius in the head's ellipse, and the sine of its angle below the
        horizontal through the ellipse's centre (0 above it; the picture's y is down)."""
        offset = points - self._centre
        radius = np.linalg.norm(offset @ self._to_unit.T, axis=-1)
        distance = np.maximum(np.linalg.norm(offset, axis=-1), 1e-9)
        return radius, np.clip(offset[..., 1] / distance, 0.0, 1.0)

    def motion(self, anchors_now: np.ndarray) -> np.ndarray:
        """The 2x3 similarity that takes the head's outline in frame 0 to where the anchors'
        camera-frame positions ``anchors_now`` put it: the projected centre's shift, the
        distance's scale and the roll of the anchors' projections (of the affine that
        takes frame 0's to them, least squares)."""
        projected = self.camera.project(anchors_now)
        (a, b, _), (c, d, _) = np.linalg.lstsq(self._design, projected, rcond=None)[0].T
        roll = np.arctan2(c - b, a + d)
        centre = np.asarray(anchors_now, np.float64).mean(axis=0)
        scale = self.centre0[2] / centre[2]
        linear = scale * np.array([[np.cos(roll), -np.sin(roll)], [np.sin(roll), np.cos(roll)]])
        before, after = self.camera.project(self.centre0), self.camera.project(centre)
        return np.column_stack([linear, after - linear @ before])

    def picture(self, anchors_now: np.ndarray) -> np.ndarray:
        """Frame 0 warped to the head's current position, (H, W, 3) float32, from the
        anchors' camera-frame positions now."""
        return self.pictures(anchors_now, [self.reach], self.backdrop)[0]

    def pictures(
        self,
        anchors_now: np.ndarray,
        reaches: list[Reach],
        backdrop: np.ndarray,
        stride: int = 1,
    ) -> list[np.ndarray]:
        """``backdrop`` (frame 0 in some form, of its size) warped to the head's current
        position at each of ``reaches``, the head's motion found once; with a ``stride``,
        only every stride-th pixel of every stride-th row (``[::stride, ::stride]`` of the
        whole picture, exactly)."""
        inverse = cv2.invertAffineTransform(self.motion(anchors_now))
        # how far each pixel moves if it follows the head fully: (A^-1 - I) x
        shift = inverse - np.eye(2, 3)
        width, height = self._size
        corners = np.array([[0, 0, 1], [width, 0, 1], [0, height, 1], [width, height, 1]])
        if np.max(np.abs(corners @ shift.T)) < STILL_PIXELS:  # affine: largest at a corner
            return [backdrop[::stride, ::stride]] * len(reaches)
        # how fully a pixel follows the head: by where it was in frame 0
        came_from = self._coarse @ inverse[:, :2].T + inverse[:, 2]
        from_radius, from_below = self._radius_below(came_from)
        x, y = self._x[::stride, ::stride], self._y[::stride, ::stride]
        (a, b, c), (d, e, f) = shift.astype(np.float32)
        move_x, move_y = a * x + b * y + c, d * x + e * y + f
        warped = []
        for reach in reaches:
            radius = _shortened(from_radius, from_below, reach.below)
            if reach.clears_frame0_head:
                # ... or by where it is, if nearer the head: frame 0's head there moves away
                at = _shortened(self._radius, self._below, reach.below)
                radius = np.minimum(radius, at)
            beyond = np.clip((radius - reach.followed) / reach.falloff, 0.0, 1.0)
            follows = (1.0 - _smoothstep(beyond)).astype(np.float32)
            follows = cv2.resize(follows, self._size, interpolation=cv2.INTER_LINEAR)
            follows = follows[::stride, ::stride]
            warped.append(
                cv2.remap(
                    backdrop,
                    x + follows * move_x,
                    y + follows * move_y,
                    interpolation=cv2.INTER_LINEAR,
                    # hair and walls continue; an edge repeated streaks
                    borderMode=cv2.BORDER_REFLECT_101,
                )
            )
        return warped


def photo_surround(
    model: HeadModel,
    camera: Camera,
    photo: Photo,
    backdrop: np.ndarray,
    reach: Reach = DEFAULT_REACH,
) -> Surround:
    """The surround of a person's ``photo`` (``fapcodec.render.appearance.Photo``) over
    ``backdrop`` (frame 0), as the renderer shows it."""
    anchors = rigid_vertices(model)
    at_frame0 = photo.vertex_uv * np.array([camera.width, camera.height]) - 0.5
    return Surround(
        backdrop,
        camera,
        anchors,
        photo.vertex_camera[anchors],
        at_frame0[skin_vertices(model)],
        reach,
    )


def _shortened(radius: np.ndarray, below: np.ndarray, shortening: float) -> np.ndarray:
    """``radius`` with its part beyond the head's own ellipse (1) counted ``1 + shortening
    * below`` times: the neck and shoulders follow less, frame 0's face within the ellipse
    as fully as beside it."""
    if not shortening:
        return radius
    return np.where(radius > 1.0, 1.0 + (radius - 1.0) * (1.0 + shortening * below), radius)


def _smoothstep(t: np.ndarray) -> np.ndarray:
    """0 at 0, 1 at 1, flat at both (t within [0, 1])."""
    return t * t * (3.0 - 2.0 * t)


def _coarse_count(pixels: int) -> int:
    return max(2, -(-pixels // FIELD_STRIDE) + 1)


def seam_weight(covered: np.ndarray) -> np.ndarray:
    """Per pixel, how much of the render a composite shows: 0 off the model, rising with
    the distance from the silhouette to 1 at SEAM_BLEND_PIXELS inside."""
    inside = cv2.distanceTransform(covered.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.minimum(inside / np.float32(SEAM_BLEND_PIXELS), 1.0)
