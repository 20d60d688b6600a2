"""A URDF arm as the MJCF text MuJoCo and pinocchio both read (the WAM's ``mjcf.py`` does this for an MJCF).

One body per link, in the URDF's frames: a body sits at its joint's origin, a chain joint turns about its URDF
axis through the body origin, fixed and locked joints (gripper fingers, held at ``description.locked``) give
jointless bodies. Inertials keep the URDF's numbers (an inertial rotated by rpy is re-expressed in the link
frame). Collision shapes: URDF boxes, cylinders and spheres are kept; each mesh becomes the capsules fitted to
it (``capsules.py``: one, or up to three where one is too coarse), because the collision kernel's exact tests
are for primitives. Geom names: ``<link>_c<k>`` for collision k of a link, ``<link>_c<k>_<i>`` for the capsules
of a mesh fitted with several. The ``flange`` and
``tool`` sites sit on the last chain body (not in a jointless child: pinocchio 4.1 misplaces such sites, see
assets/wam/wam.xml). Motors ``act_<joint>`` with ctrlrange = the torque limits. Every number is written with
full ``repr`` precision, so both parsers see the same values.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .capsules import Capsule, fit_mesh_file
from .description import RobotDescription, RobotModelError, Urdf, UrdfJoint, rpy_matrix
from .limits import Limits

DESCRIPTION_TEXT = "chekhov_robot"
"""Name of the MJCF custom text that holds the description's recipe (``RobotDescription.recipe``)."""
GEOM_DEFAULTS = {"contype": "1", "conaffinity": "2", "condim": "3", "rgba": "0.78 0.80 0.83 1"}
"""As the WAM's: the arm touches obstacles (contype 2 / conaffinity 1) and never itself in MuJoCo."""


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    t = float(np.trace(R))
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = (0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s)
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k]) * 2
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (R[j, i] + R[i, j]) / s
        v[k] = (R[k, i] + R[i, k]) / s
        q = ((R[k, j] - R[j, k]) / s, v[0], v[1], v[2])
    n = math.sqrt(sum(c * c for c in q))
    w, x, y, z = (float(c) / n for c in q)
    return w, x, y, z


def _pose(xyz, rpy) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(rpy)
    T[:3, 3] = xyz
    return T


def _place(el: ET.Element, T: np.ndarray) -> None:
    if np.any(T[:3, 3] != 0):
        el.set("pos", _fmt(T[:3, 3]))
    if not np.array_equal(T[:3, :3], np.eye(3)):
        el.set("quat", _fmt(_quat(T[:3, :3])))


def link_capsules(desc: RobotDescription, cache_dir: Path | None = None) -> dict[tuple[str, int], tuple[Capsule, ...]]:
    """The fitted capsules of every mesh collision, in its link's frame, keyed by (link, collision index)."""
    urdf = _urdf(desc)
    out = {}
    for link in urdf.links.values():
        for k, col in enumerate(link.collisions):
            if col.kind == "mesh":
                assert col.mesh is not None
                caps = fit_mesh_file(col.mesh, col.params, cache_dir)
                T = _pose(col.xyz, col.rpy)
                out[(link.name, k)] = tuple(c.transformed(T[:3, :3], T[:3, 3]) for c in caps)
    return out


def _urdf(desc: RobotDescription) -> Urdf:
    if desc.urdf is None:
        raise RobotModelError(f"robot.model: {desc.model_path} is not a URDF description")
    return desc.urdf


def urdf_xml(desc: RobotDescription, limits: Limits, mount_position: np.ndarray | None = None,
             mount_yaw: float | None = None, *, cache_dir: Path | None = None,
             capsules: dict[tuple[str, int], tuple[Capsule, ...]] | None = None) -> str:
    """The MJCF text of a URDF arm alone, mounted at ``mount_position`` / ``mount_yaw`` (default: the origin)."""
    urdf = _urdf(desc)
    caps = link_capsules(desc, cache_dir) if capsules is None else capsules
    chain = {j.name: i for i, j in enumerate(urdf.chain)}
    root = ET.Element("mujoco", model=desc.name)
    ET.SubElement(root, "compiler", angle="radian", inertiafromgeom="false", autolimits="true")
    ET.SubElement(root, "option", timestep="0.001", integrator="implicitfast", gravity="0 0 -9.81")
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", attrib=dict(GEOM_DEFAULTS))
    ET.SubElement(default, "site", size="0.01", rgba="1 0.3 0.1 1")
    world = ET.SubElement(root, "worldbody")
    mount = ET.SubElement(world, "body", name=desc.mount_body)
    ET.SubElement(mount, "inertial", pos="0 0 0", mass="0", diaginertia="0 0 0")
    T = np.eye(4)
    if mount_position is not None:
        T[:3, 3] = mount_position
    if mount_yaw is not None:
        c, s = math.cos(mount_yaw), math.sin(mount_yaw)
        T[:2, :2] = [[c, -s], [s, c]]
    base = ET.SubElement(mount, "body", name=urdf.root)
    _place(base, T @ _pose(urdf.base_xyz, urdf.base_rpy))
    tip = urdf.chain[-1].child
    sites = {"flange": desc.flange_frame, "tool": desc.tool_frame}
    tip_body: list[ET.Element] = []

    def build(body: ET.Element, link: str, joint: UrdfJoint | None, below_tip: np.ndarray | None) -> None:
        """Fill ``body`` for ``link``; ``below_tip``: the link's pose in the tip body once past the last joint."""
        ul = urdf.links[link]
        if ul.mass > 0 or joint is not None and joint.name in chain:
            _inertial(body, ul, link)
        else:
            ET.SubElement(body, "inertial", pos="0 0 0", mass="0", diaginertia="0 0 0")
        if joint is not None and joint.name in chain:
            i = chain[joint.name]
            attrs = {"name": joint.name, "pos": "0 0 0", "axis": _fmt(joint.axis),
                     "range": _fmt((limits.position_lower[i], limits.position_upper[i])),
                     "damping": repr(joint.damping), "frictionloss": repr(joint.friction)}
            if desc.armature is not None:
                attrs["armature"] = repr(float(desc.armature[i]))
            ET.SubElement(body, "joint", attrib=attrs)
        for k, col in enumerate(ul.collisions):
            _geom(body, link, k, col, caps)
        if link == tip:
            tip_body.append(body)
            below_tip = np.eye(4)
        if below_tip is not None:
            for site, frame in sites.items():
                if frame == link:
                    el = ET.SubElement(tip_body[0], "site", name=site)
                    _place(el, below_tip)
        for j in urdf.children(link):
            if j.type != "fixed" and j.name not in chain and j.name not in desc.locked:
                raise RobotModelError(f"robot.model: joint {j.name!r} is neither on the chain, fixed, nor locked")
            P = _pose(j.xyz, j.rpy)
            if j.name in desc.locked:
                P = P @ _motion(j, float(desc.locked[j.name]))
            child = ET.SubElement(body, "body", name=j.child)
            _place(child, P)
            build(child, j.child, j, None if below_tip is None else below_tip @ P)

    build(base, urdf.root, None, None)
    for name in sites:
        if root.find(f".//site[@name='{name}']") is None:
            raise RobotModelError(f"robot.{name}_frame: {sites[name]!r} is not on the arm's last link")
    custom = ET.SubElement(root, "custom")  # which arm this text is: Robot(mjcf_xml, limits) reads it back
    ET.SubElement(custom, "text", name=DESCRIPTION_TEXT, data=json.dumps(desc.recipe(), sort_keys=True))
    act = ET.SubElement(root, "actuator")
    for i, (jname, aname) in enumerate(zip(desc.joint_names, desc.actuator_names)):
        ET.SubElement(act, "motor", name=aname, joint=jname, gear="1",
                      ctrlrange=_fmt((-limits.torque[i], limits.torque[i])))
    return ET.tostring(root, encoding="unicode")


def _motion(j: UrdfJoint, value: float) -> np.ndarray:
    """The child's displacement of a locked joint at ``value`` (prismatic: along the axis; revolute: about it)."""
    axis = np.asarray(j.axis, float)
    axis = axis / np.linalg.norm(axis)
    M = np.eye(4)
    if j.type == "prismatic":
        M[:3, 3] = value * axis
    elif j.type in ("revolute", "continuous"):
        import pinocchio as pin

        M[:3, :3] = pin.exp3(axis * value)
    else:
        raise RobotModelError(f"robot.model: joint {j.name!r} of type {j.type!r} cannot be locked")
    return M


def _inertial(body: ET.Element, ul, link: str) -> None:
    ixx, iyy, izz, ixy, ixz, iyz = ul.inertia
    if not ul.mass > 0:
        raise RobotModelError(f"robot.model: link {link!r} moves with a joint but has no mass")
    ET.SubElement(body, "inertial", pos=_fmt(ul.com), mass=repr(float(ul.mass)),
                  fullinertia=_fmt((ixx, iyy, izz, ixy, ixz, iyz)))


def _geom(body: ET.Element, link: str, k: int, col, caps) -> None:
    name = f"{link}_c{k}"
    T = _pose(col.xyz, col.rpy)
    if col.kind == "mesh":
        pieces = caps[(link, k)]
        for i, cap in enumerate(pieces):
            ET.SubElement(body, "geom", name=name if len(pieces) == 1 else f"{name}_{i}", type="capsule",
                          fromto=_fmt((*cap.a, *cap.b)), size=repr(cap.radius))
        return
    el = ET.SubElement(body, "geom", name=name)
    if col.kind == "box":
        el.set("type", "box")
        el.set("size", _fmt(0.5 * np.asarray(col.params)))
    elif col.kind == "cylinder":
        el.set("type", "cylinder")
        el.set("size", _fmt((col.params[0], 0.5 * col.params[1])))
    else:
        el.set("type", "sphere")
        el.set("size", repr(float(col.params[0])))
    _place(el, T)
