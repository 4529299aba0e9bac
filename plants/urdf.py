"""URDF robots of example-robot-data, prepared once as the one file MuJoCo and Pinocchio load.

:func:`prepare_urdf` turns a URDF of the installed ``example-robot-data`` package into the
text both simulators read: ``package://example-robot-data/`` mesh paths resolved to the
installed share folder, visual meshes MuJoCo cannot read (``.dae``) dropped so that the
link's collision STL is what is displayed, chosen joints locked (made ``fixed``, at their
zero position), limits the URDF leaves empty filled in from the robot's description, and
the plant's faults written into the file itself (a payload link on the end effector, added
joint damping and friction), so that the Pinocchio model and the MuJoCo model always
describe the same robot. :func:`urdf_features` reports which URDF features each side uses.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.metadata
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from plantlab.plants.errors import PlantError

PACKAGE = "example-robot-data"
PACKAGE_URL = "package://example-robot-data/"
#: radius (m) of the solid sphere a payload is modelled as (its inertia ``2/5 m r^2``)
PAYLOAD_RADIUS = 0.03


@functools.cache
def robot_data_root() -> Path:
    """The ``share/example-robot-data`` folder of the installed package.

    Found from the package's installed-file list (it has no Python module), not from a
    fixed path.

    Raises
    ------
    PlantError
        If example-robot-data is not installed or ships no ``robots`` folder.
    """
    try:
        dist = importlib.metadata.distribution(PACKAGE)
    except importlib.metadata.PackageNotFoundError as exc:
        raise PlantError(f"{PACKAGE} is not installed (pip install {PACKAGE})") from exc
    for file in dist.files or ():
        parts = Path(file).parts
        if "example-robot-data" in parts and "robots" in parts:
            share = parts[: parts.index("robots")]
            root = Path(dist.locate_file(Path(*share)))
            if (root / "robots").is_dir():
                return root
    raise PlantError(f"{PACKAGE} {dist.version} ships no share/example-robot-data/robots folder")


@dataclasses.dataclass(frozen=True)
class RobotDescription:
    """What plantlab adds to one robot's URDF.

    Attributes
    ----------
    urdf : str
        Path below ``robots/`` of the package.
    joints : tuple of str
        The actuated joints in the kinematic tree's order (MuJoCo's and Pinocchio's), the
        order of the state and inputs (checked against the file).
    end_effector : str
        The link whose frame is the end effector (a Pinocchio frame, a MuJoCo site).
    home : tuple of float
        A configuration inside the limits, away from singularities (rad).
    locked : tuple of str
        Joints made ``fixed`` at zero (grippers): their links ride on the parent.
    effort, velocity : tuple of float, optional
        Limits (N m, rad/s) written where the URDF has none (a zero counts as none).
    position : tuple of (float, float), optional
        Position limits (rad) written where the URDF has none.
    camera : tuple
        ``(lookat xyz, distance, azimuth, elevation)`` of the ``main`` camera.
    floor : float
        Height (m) of the displayed floor (below a pendulum's reach).
    friction_fault : tuple of float
        The robot's joint-friction fault: added viscous damping (N m s/rad) and Coulomb
        friction (N m) on every joint.
    note : str
        What was changed and why (shown in the docs).
    """

    urdf: str
    joints: tuple[str, ...]
    end_effector: str
    home: tuple[float, ...]
    locked: tuple[str, ...] = ()
    effort: tuple[float, ...] | None = None
    velocity: tuple[float, ...] | None = None
    position: tuple[tuple[float, float], ...] | None = None
    camera: tuple[tuple[float, float, float], float, float, float] = ((0, 0, 0.4), 1.8, 135, -25)
    floor: float = 0.0
    friction_fault: tuple[float, float] = (0.0, 0.0)
    note: str = ""


def _number(element: ET.Element, attribute: str, default: float = 0.0) -> float:
    """The attribute as a float (missing or empty: ``default``).

    Raises
    ------
    PlantError
        For a value that is not a number, naming the element and attribute.
    """
    text = element.get(attribute)
    if text is None or not text.strip():
        return default
    try:
        return float(text)
    except ValueError as exc:
        raise PlantError(f"URDF <{element.tag}> attribute {attribute}={text!r} is not a "
                         "number") from exc


def _limit(joint: ET.Element) -> ET.Element:
    found = joint.find("limit")
    return ET.SubElement(joint, "limit") if found is None else found


def _fill(limit: ET.Element, attribute: str, value: float) -> None:
    """Write ``value`` where the URDF's attribute is missing or zero."""
    if _number(limit, attribute) == 0.0:
        limit.set(attribute, repr(float(value)))


def _add_dynamics(joint: ET.Element, damping: float, friction: float) -> None:
    if damping == 0.0 and friction == 0.0:
        return
    dyn = joint.find("dynamics")
    if dyn is None:
        dyn = ET.SubElement(joint, "dynamics")
    for attribute, extra in (("damping", damping), ("friction", friction)):
        dyn.set(attribute, repr(_number(dyn, attribute) + extra))


def _add_payload(root: ET.Element, parent: str, mass: float) -> None:
    """A solid-sphere payload link fixed at the origin of ``parent``."""
    inertia = 0.4 * mass * PAYLOAD_RADIUS**2
    link = ET.SubElement(root, "link", name="payload")
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(float(mass)))
    ET.SubElement(inertial, "inertia", ixx=repr(inertia), iyy=repr(inertia), izz=repr(inertia),
                  ixy="0", ixz="0", iyz="0")
    visual = ET.SubElement(link, "visual")
    ET.SubElement(ET.SubElement(visual, "geometry"), "sphere", radius=repr(PAYLOAD_RADIUS))
    joint = ET.SubElement(root, "joint", name="payload_joint", type="fixed")
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link="payload")
    ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")


def prepare_urdf(path: str | Path, description: RobotDescription, payload_mass: float = 0.0,
                 joint_damping: float = 0.0, joint_friction: float = 0.0) -> str:
    """The URDF text MuJoCo and Pinocchio both load (see the module docstring).

    Parameters
    ----------
    path : str or Path
        The URDF file (``package://example-robot-data/`` paths resolve to the installed
        package; relative mesh paths to the file's folder).
    description : RobotDescription
        Joints, locks and missing limits.
    payload_mass : float
        A payload (kg) fixed at the end-effector frame (0: none).
    joint_damping, joint_friction : float
        Viscous damping (N m s/rad) and Coulomb friction (N m) added to every actuated joint.

    Raises
    ------
    PlantError
        For an unreadable or malformed file, or actuated joints that differ from the
        description's.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise PlantError(f"cannot read URDF {path}: {exc}") from exc
    if root.tag != "robot":
        raise PlantError(f"{path} is not a URDF (root element <{root.tag}>, not <robot>)")
    for tag in ("gazebo", "transmission"):  # simulator plugins neither side reads
        for element in root.findall(tag):
            root.remove(element)
    share = robot_data_root() if PACKAGE_URL in path.read_text(errors="replace") else None
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is not None and mesh.get("filename", "").lower().endswith(".dae"):
                link.remove(visual)  # the collision STL is displayed instead
        for mesh in link.iter("mesh"):
            name = mesh.get("filename", "")
            if name.startswith(PACKAGE_URL) and share is not None:
                mesh.set("filename", str(share / name[len(PACKAGE_URL):]))
            elif name and not Path(name).is_absolute() and "://" not in name:
                mesh.set("filename", str(path.parent / name))
    joints = {j.get("name"): j for j in root.findall("joint")}
    for name in description.locked:
        if name not in joints:
            raise PlantError(f"{path.name}: no joint {name!r} to lock")
        joints[name].set("type", "fixed")
    continuous = sorted(n for n, j in joints.items() if j.get("type") == "continuous")
    if continuous:
        raise PlantError(f"{path.name}: continuous joints {continuous} are not supported "
                         "(their position is a unit complex number in Pinocchio, nq != nv); "
                         "lock them or make them revolute with limits")
    actuated = {n for n, j in joints.items() if j.get("type") in ("revolute", "prismatic")}
    if actuated != set(description.joints):
        raise PlantError(f"{path.name}: actuated joints {sorted(actuated)} differ from the "
                         f"description's {sorted(description.joints)}")
    for i, name in enumerate(description.joints):
        limit = _limit(joints[name])
        if description.effort is not None:
            _fill(limit, "effort", description.effort[i])
        if description.velocity is not None:
            _fill(limit, "velocity", description.velocity[i])
        if description.position is not None and _number(limit, "lower") == _number(
                limit, "upper"):
            limit.set("lower", repr(float(description.position[i][0])))
            limit.set("upper", repr(float(description.position[i][1])))
        _add_dynamics(joints[name], joint_damping, joint_friction)
    if payload_mass > 0:
        _add_payload(root, description.end_effector, payload_mass)
    # MuJoCo's URDF options: keep the visual geoms and every link as a body
    compiler = ET.SubElement(ET.SubElement(root, "mujoco"), "compiler")
    compiler.attrib.update(discardvisual="false", fusestatic="false", strippath="false")
    return ET.tostring(root, encoding="unicode")


def pinocchio_model(urdf_text: str) -> pin.Model:
    """Pinocchio's fixed-base model of the prepared URDF text."""
    try:
        return pin.buildModelFromXML(urdf_text)
    except (RuntimeError, ValueError) as exc:
        raise PlantError(f"Pinocchio cannot build the URDF: {exc}") from exc


def urdf_features(urdf_text: str, model: mujoco.MjModel, pin_model: pin.Model
                  ) -> dict[str, dict[str, Any]]:
    """Which URDF features the file has and how MuJoCo and Pinocchio treat each.

    Returns ``{feature: {"present": bool, "mujoco": str, "pinocchio": str}}``; where both
    sides store a value (position limits, damping, friction) the entries say whether the
    stored values agree.
    """
    root = ET.fromstring(urdf_text)
    joints = [j for j in root.findall("joint") if j.get("type") in ("revolute", "prismatic")]
    dyn = [j.find("dynamics") for j in joints]

    def has(attribute: str) -> bool:
        return any(d is not None and _number(d, attribute) != 0 for d in dyn)

    n = pin_model.nv
    ranges = model.jnt_range[[model.joint(name).id for name in list(pin_model.names)[1:]]]
    same_range = np.allclose(ranges[:, 0], pin_model.lowerPositionLimit) and np.allclose(
        ranges[:, 1], pin_model.upperPositionLimit)
    return {
        "inertial": {"present": True, "mujoco": "used (body mass, inertia, frame)",
                     "pinocchio": "used (CRBA, RNEA, ABA)"},
        "position limits": {
            "present": True,
            "mujoco": "used: joint-limit constraint" + ("" if same_range else " (DIFFERS)"),
            "pinocchio": "stored (lowerPositionLimit), ignored by the dynamics"},
        "velocity limits": {"present": bool(np.any(pin_model.velocityLimit > 0)),
                            "mujoco": "ignored", "pinocchio": "stored, ignored"},
        "effort limits": {"present": bool(np.any(pin_model.effortLimit > 0)),
                          "mujoco": "used: joint actuatorfrcrange (clamps the actuator "
                                    "force); plantlab's actuators get them as ctrlrange"
                                    + ("" if np.allclose(model.jnt_actfrcrange[:, 1],
                                                         pin_model.effortLimit)
                                       else " (DIFFERS)"),
                          "pinocchio": "stored, ignored"},
        "damping": {"present": has("damping"),
                    "mujoco": "used: dof_damping (implicit in the integrator)",
                    "pinocchio": "stored (model.damping), ignored by ABA; plantlab's paper "
                                 "mode adds -D q'"
                                 + ("" if np.allclose(model.dof_damping, pin_model.damping)
                                    else " (DIFFERS)")},
        "friction": {"present": has("friction"),
                     "mujoco": "used: dof_frictionloss (dry-friction constraint)",
                     "pinocchio": "stored (model.friction), ignored; paper mode ignores it"},
        "fixed joints": {"present": any(j.get("type") == "fixed" for j in root.findall("joint")),
                         "mujoco": "bodies without joints (fusestatic off)",
                         "pinocchio": "frames, inertia merged into the parent"},
        "meshes": {"present": root.find(".//mesh") is not None,
                   "mujoco": "STL collision meshes displayed, .dae visuals dropped; "
                             "contacts off (contype 0)",
                   "pinocchio": "not loaded (no geometry model)"},
        "armature": {"present": False, "mujoco": "not in URDF (0)",
                     "pinocchio": f"not in URDF (0 x {n})"},
    }
