"""Camera images with PyBullet's TinyRenderer (CPU; the EGL plugin draws cloth black).

``render(world, eye=..., target=..., up=..., width=..., height=..., hfov_deg=...)``
returns an (H, W, 3) uint8 RGB frame. Lighting is one fixed directional light
with a strong ambient term, so the simple flat colours of the scene stay clear.
"""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.world import World

LIGHT_DIRECTION = (0.4, -0.6, 1.0)
NEAR_M, FAR_M = 0.03, 12.0


def vertical_fov_deg(hfov_deg: float, width: int, height: int) -> float:
    """The vertical field of view (degrees) of a camera with horizontal ``hfov_deg``."""
    half = math.radians(hfov_deg) / 2.0
    return math.degrees(2.0 * math.atan(math.tan(half) * height / width))


def render(
    world: World,
    *,
    eye: np.ndarray,
    target: np.ndarray,
    up: np.ndarray,
    width: int,
    height: int,
    hfov_deg: float,
) -> np.ndarray:
    """Render the world from ``eye`` looking at ``target``: (height, width, 3) uint8 RGB."""
    p = world.p
    view = p.computeViewMatrix(
        [float(v) for v in eye],
        [float(v) for v in target],
        [float(v) for v in up],
        physicsClientId=world.client,
    )
    proj = p.computeProjectionMatrixFOV(
        vertical_fov_deg(hfov_deg, width, height),
        width / height,
        NEAR_M,
        FAR_M,
        physicsClientId=world.client,
    )
    _, _, rgba, _, _ = p.getCameraImage(
        width,
        height,
        view,
        proj,
        renderer=p.ER_TINY_RENDERER,
        lightDirection=list(LIGHT_DIRECTION),
        lightAmbientCoeff=0.55,
        lightDiffuseCoeff=0.5,
        lightSpecularCoeff=0.05,
        shadow=0,
        flags=p.ER_NO_SEGMENTATION_MASK,
        physicsClientId=world.client,
    )
    frame = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
    return np.ascontiguousarray(frame[:, :, :3])
