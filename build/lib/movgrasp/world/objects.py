"""Objects of the experiments (paper Sec. IV-B, V-C to V-E; Fig. 3(c), Fig. 6).

The taught object is a red cylinder. Untaught ones: a red ball, a red box, a red irregular
"apple" whose path wobbles, a blue container and a silver can (the hue limitation of
Sec. V-E), and a larger red cylinder (a second size). All fit the OpenManipulator-X gripper
(20-75 mm stroke) and its 500 g payload. Sizes are YCB-like small items.

Each object becomes one free body named ``object`` (geoms ``object_*``) added to the scene
in code, plus a weld ``hold`` to the mocap body ``hand`` that holds it until release.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from movgrasp.errors import ConfigError

# Contact bits: scenery 1, objects 2, arm 4 (see scene.xml / open_manipulator_x.xml).
OBJECT_CONTYPE = 2
OBJECT_CONAFFINITY = 1 | 2 | 4
# Gripper geometry (open_manipulator_x.xml): the palm's collision box ends 32 mm above the
# point between the pads; a grasp keeps it this far above the object's top.
PALM_TO_TOOL_M = 0.032
PALM_CLEARANCE_M = 0.006


@dataclass(frozen=True)
class ObjectSpec:
    """An object's shape and material.

    Attributes:
        name: registry key.
        shape: ``cylinder`` | ``sphere`` | ``box`` | ``apple`` (two fused spheres).
        size: MuJoCo geom size (cylinder: radius, half-height; sphere: radius; box: half sizes;
            apple: main radius, lobe radius).
        rgba: colour (hue matters: the learned policy keys on red).
        mass: kg.
        friction: sliding, torsional, rolling.
        condim: 6 with rolling friction makes round objects ride the belt instead of rolling
            at 2/7 of its speed.
        upright: whether "tipped" is meaningful (false for balls and apples).
        wobble_m: apple only: amplitude of the side-to-side sway of its path.
        wobble_period_s: apple only: period of the sway.
    """

    name: str
    shape: str
    size: tuple[float, ...]
    rgba: tuple[float, float, float, float]
    mass: float
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    condim: int = 4
    upright: bool = True
    wobble_m: float = 0.0
    wobble_period_s: float = 1.0

    @property
    def rest_height(self) -> float:
        """Height of the body origin above the belt when the object rests upright."""
        if self.shape == "cylinder":
            return self.size[1]
        if self.shape == "box":
            return self.size[2]
        return self.size[0]  # sphere, apple

    @property
    def half_width(self) -> float:
        """Half the object's extent across the gripper (what the pads squeeze)."""
        if self.shape == "box":
            return max(self.size[0], self.size[1])
        return self.size[0]

    @property
    def top(self) -> float:
        if self.shape == "box":
            return 2 * self.size[2]
        if self.shape == "cylinder":
            return 2 * self.size[1]
        return 2 * self.size[0]

    @property
    def grasp_height(self) -> float:
        """Height above the belt of the point between the pads at a grasp: the object's
        centre, or higher for tall objects so the palm stays clear of the top."""
        return max(self.rest_height, self.top - PALM_TO_TOOL_M + PALM_CLEARANCE_M)

    @property
    def grasp_offset(self) -> float:
        """``grasp_height - rest_height``: add to the object's centre height."""
        return self.grasp_height - self.rest_height


RED = (0.85, 0.08, 0.06, 1.0)
OBJECTS: dict[str, ObjectSpec] = {
    o.name: o
    for o in (
        ObjectSpec("red_cylinder", "cylinder", (0.016, 0.030), RED, 0.045),
        ObjectSpec("red_cylinder_large", "cylinder", (0.022, 0.040), RED, 0.090),
        ObjectSpec("red_ball", "sphere", (0.020,), RED, 0.030, (1.0, 0.005, 0.002), 6, upright=False),
        ObjectSpec("red_box", "box", (0.015, 0.015, 0.025), RED, 0.040),
        ObjectSpec(
            "red_apple", "apple", (0.021, 0.016), RED, 0.060, (1.0, 0.005, 0.002), 6, False, 0.012, 1.3
        ),
        ObjectSpec("blue_container", "cylinder", (0.024, 0.025), (0.10, 0.25, 0.85, 1.0), 0.030),
        ObjectSpec("silver_can", "cylinder", (0.022, 0.045), (0.75, 0.76, 0.78, 1.0), 0.060),
    )
}
TAUGHT_OBJECT = "red_cylinder"


def get_object(name: str) -> ObjectSpec:
    if not isinstance(name, str) or name not in OBJECTS:
        raise ConfigError(f"object: unknown object {name!r}; allowed: {sorted(OBJECTS)}")
    return OBJECTS[name]


def add_object(spec: mujoco.MjSpec, obj: ObjectSpec) -> None:
    """Add ``obj`` as the free body ``object`` and the weld ``hold`` (object to ``hand``)."""
    body = spec.worldbody.add_body(name="object", pos=[-0.33, 0.17, obj.rest_height])
    body.add_freejoint(name="object")
    common = dict(
        contype=OBJECT_CONTYPE,
        conaffinity=OBJECT_CONAFFINITY,
        condim=obj.condim,
        friction=list(obj.friction),
        rgba=list(obj.rgba),
    )
    if obj.shape == "cylinder":
        body.add_geom(name="object_0", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[obj.size[0], obj.size[1], 0], **common)
    elif obj.shape == "sphere":
        body.add_geom(name="object_0", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[obj.size[0], 0, 0], **common)
    elif obj.shape == "box":
        body.add_geom(name="object_0", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(obj.size), **common)
    elif obj.shape == "apple":
        r, lobe = obj.size
        body.add_geom(name="object_0", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0], **common)
        # An off-centre lobe makes the shape and its mass irregular (it rocks as it rides).
        body.add_geom(
            name="object_1", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[lobe, 0, 0], pos=[0.007, 0.004, 0.004], **common
        )
        body.add_geom(
            name="object_stem",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[0.0015, 0.005, 0],
            pos=[0, 0, r + 0.003],
            rgba=[0.35, 0.22, 0.1, 1],
            contype=0,
            conaffinity=0,
        )
    else:  # pragma: no cover - registry is fixed
        raise ConfigError(f"object {obj.name}: unknown shape {obj.shape!r}")
    # Geoms get their inertia from the default density; object_mass_scale sets the mass.
    spec.add_equality(
        name="hold",
        type=mujoco.mjtEq.mjEQ_WELD,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        name1="object",
        name2="hand",
        data=np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0], dtype=float),  # anchor, relpose (pos, quat), torquescale
        solref=[0.01, 1.0],
    )


def object_mass_scale(model: mujoco.MjModel, obj: ObjectSpec) -> None:
    """Scale the object body's inertia so its mass equals ``obj.mass`` (geoms use default density)."""
    bid = model.body("object").id
    scale = obj.mass / model.body_mass[bid]
    model.body_mass[bid] = obj.mass
    model.body_inertia[bid] *= scale
    mujoco.mj_setConst(model, mujoco.MjData(model))
