"""The pybullet bodies of :class:`sitl_shim.physics.world.SimWorld`: the engine's settings, the
obstacles (floor, walls, cylinders) and the vehicle's rigid body, created in that order (body ids)."""

from __future__ import annotations

import math

import pybullet as p

from scenario_schema import Vehicle
from sitl_shim.physics.shim_math import GRAVITY_M_S2

from sitl_shim.physics.frames import ned_to_pb, yaw_ned_to_pb


def _yaw_quat_pb(yaw_pb: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(0.5 * yaw_pb), math.cos(0.5 * yaw_pb))


def connect_engine(dt: float, gui: bool) -> int:
    """A fresh pybullet client with gravity and the fixed step ``dt``; its id."""
    cid = p.connect(p.GUI if gui else p.DIRECT)
    p.resetSimulation(physicsClientId=cid)
    p.setGravity(0.0, 0.0, -GRAVITY_M_S2, physicsClientId=cid)
    p.setPhysicsEngineParameter(
        fixedTimeStep=dt,
        numSubSteps=0,
        numSolverIterations=50,
        deterministicOverlappingPairs=1,
        physicsClientId=cid,
    )
    return cid


def create_obstacles(cid: int, world) -> tuple[list[str], list[int]]:
    """The floor, then the walls and the cylinders of ``world``: (names, body ids), in that order."""
    names: list[str] = ["floor"]
    ids: list[int] = []
    floor_shape = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
    floor = p.createMultiBody(0.0, floor_shape, physicsClientId=cid)
    p.changeDynamics(
        floor, -1, lateralFriction=world.floor.friction, restitution=world.floor.restitution, physicsClientId=cid
    )
    ids.append(floor)
    for w in world.walls:
        shape = p.createCollisionShape(
            p.GEOM_BOX, halfExtents=(0.5 * w.length_m, 0.5 * w.thickness_m, 0.5 * w.height_m), physicsClientId=cid
        )
        pos = ned_to_pb((w.position_m[0], w.position_m[1], -0.5 * w.height_m))
        body = p.createMultiBody(
            0.0, shape, basePosition=pos, baseOrientation=_yaw_quat_pb(yaw_ned_to_pb(w.yaw_rad)), physicsClientId=cid
        )
        p.changeDynamics(body, -1, lateralFriction=w.friction, restitution=w.restitution, physicsClientId=cid)
        names.append(w.name)
        ids.append(body)
    for c in world.cylinders:
        shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=c.radius_m, height=c.length_m, physicsClientId=cid)
        if c.axis == "vertical":
            orn = (0.0, 0.0, 0.0, 1.0)
        else:  # cylinder axis (local z) along the NED heading yaw_rad
            orn = p.getQuaternionFromEuler((0.0, 0.5 * math.pi, yaw_ned_to_pb(c.yaw_rad)), physicsClientId=cid)
        body = p.createMultiBody(0.0, shape, basePosition=ned_to_pb(c.position_m), baseOrientation=orn, physicsClientId=cid)
        p.changeDynamics(body, -1, lateralFriction=c.friction, restitution=c.restitution, physicsClientId=cid)
        names.append(c.name)
        ids.append(body)
    return names, ids


def create_vehicle_body(cid: int, vehicle: Vehicle) -> int:
    """The vehicle as one rigid box (the cage) with the vehicle's mass and inertia; its body id."""
    cage = vehicle.cage
    half = tuple(0.5 * s for s in cage.size_m)
    vshape = p.createCollisionShape(
        p.GEOM_BOX, halfExtents=half, collisionFramePosition=ned_to_pb(cage.center_m), physicsClientId=cid
    )
    body = p.createMultiBody(vehicle.mass_kg, vshape, physicsClientId=cid)
    # Bullet combines restitution and friction as products: 1.0 on the vehicle makes the
    # obstacle's values (from the scenario file) the effective ones.
    p.changeDynamics(
        body,
        -1,
        mass=vehicle.mass_kg,
        localInertiaDiagonal=tuple(vehicle.inertia_kgm2),  # diagonal: same numbers in FRD and FLU
        linearDamping=0.0,
        angularDamping=0.0,
        lateralFriction=1.0,
        spinningFriction=0.0,
        rollingFriction=0.0,
        restitution=1.0,
        physicsClientId=cid,
    )
    if cage.contact_stiffness_n_m is not None:  # a compliant cage (validated as a pair)
        p.changeDynamics(body, -1, contactStiffness=float(cage.contact_stiffness_n_m),
                         contactDamping=float(cage.contact_damping_n_s_m), physicsClientId=cid)
    return body
