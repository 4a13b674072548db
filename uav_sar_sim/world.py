"""Builds an episode's PyBullet scene from a layout: ground, cylinders, survivor body."""

from __future__ import annotations

from dataclasses import dataclass

import pybullet as p

from .layout import WorldLayout

SURVIVOR_RADIUS_M = 0.25
SURVIVOR_HEIGHT_M = 1.75


@dataclass(frozen=True)
class Scene:
    """Body ids of one built scene."""

    ground: int
    cylinders: tuple[int, ...]
    survivor: int


def build_scene(client: int, layout: WorldLayout) -> Scene:
    """Create the static world; call after ``resetSimulation``.

    The static bodies are plain collision objects (``useMaximalCoordinates``), not
    fixed-base multibodies: nothing about them is integrated, and a physics step of
    the world costs about 60 % of what it does with them as multibodies."""
    plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    plane_vis = p.createVisualShape(
        p.GEOM_BOX,
        halfExtents=[layout.area[1], layout.area[3], 0.01],
        rgbaColor=[0.55, 0.6, 0.45, 1.0],
        physicsClientId=client,
    )
    ground = p.createMultiBody(
        0, plane, plane_vis, [0, 0, 0], useMaximalCoordinates=True, physicsClientId=client
    )
    p.changeDynamics(ground, -1, lateralFriction=0.8, restitution=0.0, physicsClientId=client)
    h = layout.cylinder_height_m
    bodies = []
    for x, y, r in layout.cylinders:
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=h, physicsClientId=client)
        vis = p.createVisualShape(
            p.GEOM_CYLINDER,
            radius=r,
            length=h,
            rgbaColor=[0.45, 0.45, 0.5, 1.0],
            physicsClientId=client,
        )
        bodies.append(
            p.createMultiBody(
                0, col, vis, [x, y, h / 2.0], useMaximalCoordinates=True, physicsClientId=client
            )
        )
    sx, sy = layout.survivor
    s_col = p.createCollisionShape(
        p.GEOM_CAPSULE,
        radius=SURVIVOR_RADIUS_M,
        height=SURVIVOR_HEIGHT_M - 2 * SURVIVOR_RADIUS_M,
        physicsClientId=client,
    )
    s_vis = p.createVisualShape(
        p.GEOM_CAPSULE,
        radius=SURVIVOR_RADIUS_M,
        length=SURVIVOR_HEIGHT_M - 2 * SURVIVOR_RADIUS_M,
        rgbaColor=[0.1, 0.3, 0.9, 1.0],
        physicsClientId=client,
    )
    survivor = p.createMultiBody(
        0,
        s_col,
        s_vis,
        [sx, sy, SURVIVOR_HEIGHT_M / 2.0],
        useMaximalCoordinates=True,
        physicsClientId=client,
    )
    return Scene(ground=ground, cylinders=tuple(bodies), survivor=survivor)


def move_survivor(client: int, scene: Scene, x: float, y: float) -> None:
    """Place the survivor's (kinematic) body where the human model says it stands."""
    p.resetBasePositionAndOrientation(
        scene.survivor, [x, y, SURVIVOR_HEIGHT_M / 2.0], [0, 0, 0, 1], physicsClientId=client
    )
