"""Which arm: a robot description names its model file and everything the rest of the package needs from it.

``describe("wam")`` is the project's own MJCF (``assets/wam/wam.xml``); ``describe("panda")`` is the Franka
Panda URDF of the ``example-robot-data`` package (optional extra ``robots``: ``pip install 'chekhov[robots]'``),
found through the installed distribution's file list, never copied; ``describe("path/to/arm.urdf")`` is any
URDF with one serial chain of 7 revolute joints. From a description, ``chekhov_app.robot.model.load_robot``
builds one MJCF text (for a URDF: bodies, inertials, joints, and collision capsules fitted to the meshes, see
``urdf.py``) that MuJoCo and pinocchio both read, so the plant, the planner's model and the collision kernel
always agree.

This module reads only XML (no pinocchio, MuJoCo or trimesh): scene loading uses it to learn a robot's joint
limits before any model is built.

Panda limits (Franka datasheet, joints 1..7): velocity 2.175 x4, 2.61 x3 rad/s; acceleration 15, 7.5, 10,
12.5, 15, 20, 20 rad/s^2; jerk 7500, 3750, 5000, 6250, 7500, 10000, 10000 rad/s^3; torque 87 x4, 12 x3 N m;
positions from the URDF. A generic URDF gives positions, velocities and efforts; it has no acceleration or
jerk, which its scene must then give under ``[robot.limits]``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Mapping

import numpy as np

from .limits import NDOF, Limits

WAM = "wam"
PANDA = "panda"
PANDA_MBM = "panda_mbm"
"""The Panda with its fingers held at 0.065 m each, the finger state MotionBenchMaker's Panda problems record (their
grasps were made with it); past the hardware's 0.04 m stroke, so for ``chekhov bench mbm``, not for a real arm."""
KNOWN = (WAM, PANDA, PANDA_MBM)
PANDA_FINGER_M = 0.04
MBM_FINGER_M = 0.065
ROBOTS_EXTRA_HINT = "install the optional extra: pip install 'chekhov[robots]' (example-robot-data)"
_ERD = "example-robot-data"
_PANDA_URDF = "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf"

_PANDA_VEL = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
_PANDA_ACC = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
_PANDA_JERK = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)
_PANDA_TORQUE = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
#: Franka's "ready" pose (the arm's documented default start): elbow up, hand down.
_PANDA_HOME = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)


class RobotModelError(ValueError):
    """A robot model cannot be found or read: one line naming the model and what is wrong."""


@dataclass(frozen=True)
class UrdfCollision:
    """One <collision> of a link: its placement in the link and its shape (mesh file or primitive)."""

    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    kind: Literal["mesh", "box", "cylinder", "sphere"]
    params: tuple[float, ...]  # box size xyz; cylinder radius, length; sphere radius; mesh scale xyz
    mesh: Path | None = None


@dataclass(frozen=True)
class UrdfLink:
    name: str
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, ...]  # ixx iyy izz ixy ixz iyz about the com, in the link frame
    collisions: tuple[UrdfCollision, ...]


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float
    effort: float
    velocity: float
    damping: float
    friction: float


@dataclass(frozen=True)
class Urdf:
    """The parsed tree: links by name, joints in file order, the root link and the movable chain (root -> tip)."""

    name: str
    links: Mapping[str, UrdfLink]
    joints: tuple[UrdfJoint, ...]
    root: str
    chain: tuple[UrdfJoint, ...]
    base_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    base_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Placement of the root link under a URDF's ``world`` link (MuJoCo's own name), which becomes the mount."""

    def children(self, link: str) -> list[UrdfJoint]:
        return [j for j in self.joints if j.parent == link]


@dataclass(frozen=True, eq=False)
class RobotDescription:
    """An arm: model file and format, its 7 chain joints, hardware limits and the frames the package names.

    ``link_bodies``: the base body, then the body each chain joint moves (index = link number);
    ``hand_bodies``: rigid bodies past the last joint (MuJoCo bodies of link 7); ``tool_frame`` / ``flange_frame``:
    model frames where the ``tool`` and ``flange`` sites go; ``reach``: (shoulder, elbow, wrist) bodies of an arm
    with a spherical wrist, for IK's quick far-pose rejection (None: a looser bound from the chain's lengths);
    ``locked``: non-chain joints (gripper fingers) held at a value; ``armature``: rotor inertia [kg m^2] the
    model file lacks (None: the file's own).
    """

    name: str
    model_path: Path
    format: Literal["mjcf", "urdf"]
    joint_names: tuple[str, ...]
    limits: Limits
    home_q: tuple[float, ...]
    neutral_q: tuple[float, ...]
    link_bodies: tuple[str, ...]
    hand_bodies: tuple[str, ...]
    mount_body: str
    tool_frame: str
    flange_frame: str
    reach: tuple[str, str, str] | None = None
    locked: Mapping[str, float] = field(default_factory=dict)
    armature: tuple[float, ...] | None = None
    urdf: Urdf | None = None
    unknown_limits: tuple[str, ...] = ()
    """Limit fields the model file does not give: a scene of this robot must set them in ``[robot.limits]``."""

    @property
    def actuator_names(self) -> tuple[str, ...]:
        return tuple(f"act_{j}" for j in self.joint_names)

    def recipe(self) -> dict:
        """Plain data that ``from_recipe`` turns back into this description (written into a URDF arm's MJCF
        text, so ``Robot(mjcf_xml, limits)`` in a worker process rebuilds the same arm)."""
        model = self.name if self.name in KNOWN else str(Path(self.model_path).resolve())
        return {"model": model, "tool_frame": self.tool_frame, "flange_frame": self.flange_frame,
                "locked": {k: float(v) for k, v in sorted(self.locked.items())}}


def from_recipe(recipe: Mapping) -> RobotDescription:
    """The description ``RobotDescription.recipe`` wrote."""
    model, tool = str(recipe["model"]), str(recipe["tool_frame"])
    if model in KNOWN:
        return describe(model, tool)
    return from_urdf(Path(model), tool_frame=tool, flange_frame=str(recipe["flange_frame"]),
                     locked={str(k): float(v) for k, v in dict(recipe["locked"]).items()})


# ------------------------------------------------------------------------------------------ lookup


def panda_urdf_path() -> Path:
    """The Panda URDF inside the installed example-robot-data distribution (RobotModelError when absent)."""
    import importlib.metadata as md

    try:
        dist = md.distribution(_ERD)
    except md.PackageNotFoundError:
        raise RobotModelError(f"robot.model: 'panda' needs the {_ERD} package; {ROBOTS_EXTRA_HINT}") from None
    path = Path(str(dist.locate_file(_PANDA_URDF)))
    if not path.is_file():
        raise RobotModelError(f"robot.model: {_ERD} {dist.version} has no {_PANDA_URDF}")
    return path


def describe(model: str = WAM, tool_frame: str | None = None, *, base_dir: Path | None = None) -> RobotDescription:
    """The description of a known arm (``"wam"``, ``"panda"``) or of a URDF file.

    With ``base_dir`` (a scene's folder) the URDF path is taken from there, and it and every mesh it names must
    resolve inside that folder (symlinks followed), as a scene's mesh obstacles must: a scene never makes the
    package read a file outside its own folder. Without it, any path is read as given.
    """
    if not isinstance(model, str) or not model.strip():
        raise RobotModelError(f"robot.model: expected a known robot ({', '.join(KNOWN)}) or a .urdf path, got {model!r}")
    if tool_frame is not None and (not isinstance(tool_frame, str) or not tool_frame):
        raise RobotModelError(f"robot.tool_frame: expected a frame name, got {tool_frame!r}")
    if model == WAM:
        return _wam(tool_frame)
    if model == PANDA:
        return _panda(tool_frame)
    if model == PANDA_MBM:
        return _panda(tool_frame, MBM_FINGER_M, PANDA_MBM)
    path = Path(model)
    if path.suffix.lower() != ".urdf":
        raise RobotModelError(f"robot.model: expected a known robot ({', '.join(KNOWN)}) or a .urdf file, got {model!r}")
    root = None
    if base_dir is not None:
        root = Path(base_dir).resolve()
        path = (root / path).resolve()
        if not _inside(path, root):
            raise RobotModelError(f"robot.model: {model!r} resolves outside the scene file's folder")
    return from_urdf(path, tool_frame=tool_frame, root=root)


def _inside(path: Path, root: Path) -> bool:
    return path == root or root in path.parents


def _wam(tool_frame: str | None) -> RobotDescription:
    from .mjcf import DEFAULT_MJCF_PATH, JOINT_NAMES

    if tool_frame not in (None, "tool"):
        raise RobotModelError(f"robot.tool_frame: the WAM's tool frame is its 'tool' site (assets/wam/wam.xml), got {tool_frame!r}")
    home = (0.0, -1.9, 0.0, 3.1, 0.0, 0.0, 0.0)
    return RobotDescription(
        name=WAM, model_path=DEFAULT_MJCF_PATH, format="mjcf", joint_names=JOINT_NAMES, limits=Limits(),
        home_q=home, neutral_q=(0.0, 0.6, 0.0, 1.6, 0.0, 0.6, 0.0),
        link_bodies=("wam_base", "link1", "link2", "link3", "link4", "link5", "link6", "link7"),
        hand_bodies=("hand",), mount_body="wam_mount", tool_frame="tool", flange_frame="flange",
        reach=("link1", "link3", "link5"))


def _panda(tool_frame: str | None, finger_m: float = PANDA_FINGER_M, name: str = PANDA) -> RobotDescription:
    generic = from_urdf(panda_urdf_path(), tool_frame=tool_frame or "panda_hand_tcp", flange_frame="panda_link8",
                        locked={"panda_finger_joint1": finger_m, "panda_finger_joint2": finger_m})
    pos = generic.limits
    limits = Limits(position_lower=pos.position_lower, position_upper=pos.position_upper, velocity=np.array(_PANDA_VEL),
                    acceleration=np.array(_PANDA_ACC), jerk=np.array(_PANDA_JERK), torque=np.array(_PANDA_TORQUE))
    return RobotDescription(
        name=name, model_path=generic.model_path, format="urdf", joint_names=generic.joint_names, limits=limits,
        home_q=_PANDA_HOME, neutral_q=_PANDA_HOME, link_bodies=generic.link_bodies, hand_bodies=generic.hand_bodies,
        mount_body=generic.mount_body, tool_frame=generic.tool_frame, flange_frame=generic.flange_frame,
        locked=generic.locked,
        # not published; our choice, as for the WAM: conditions M(q) of the light wrist joints
        armature=(0.01, 0.01, 0.01, 0.01, 0.001, 0.001, 0.001), urdf=generic.urdf)


def from_urdf(path: Path, *, tool_frame: str | None = None, flange_frame: str | None = None,
              locked: Mapping[str, float] | None = None, root: Path | None = None) -> RobotDescription:
    """A description of a URDF arm: its 7 revolute chain joints; other movable joints must be in ``locked``.

    A URDF has no acceleration or jerk limits: ``limits`` holds placeholders (the velocity limit per 1 s and per
    0.1 s^2) that no scene may use; ``unknown_limits`` names them, and a scene must set both (``scene/model.py``).
    """
    urdf = parse_urdf(Path(path), root)
    locked = dict(locked or {})
    chain = urdf.chain
    if len(chain) != NDOF:
        raise RobotModelError(f"robot.model: {path} has {len(chain)} revolute joints in its chain; "
                              f"the executive, the UI and scene poses need {NDOF} (issue 18)")
    movable_rest = [j.name for j in urdf.joints if j.type not in ("fixed",) and j not in chain]
    missing = [n for n in movable_rest if n not in locked]
    if missing:
        raise RobotModelError(f"robot.model: {path}: joint {missing[0]!r} is off the arm's chain and not locked")
    tip = chain[-1].child
    hand = _rigid_below(urdf, tip, locked)
    frames = set(hand) | {tip}
    tool = tool_frame or tip
    flange = flange_frame or tip
    for what, name in (("tool_frame", tool), ("flange_frame", flange)):
        if name not in frames:
            raise RobotModelError(f"robot.{what}: {name!r} is not rigid on the last link of {path}; "
                                  f"expected one of {sorted(frames)}")
    lower = np.array([j.lower for j in chain])
    upper = np.array([j.upper for j in chain])
    vel = np.array([j.velocity for j in chain])
    eff = np.array([j.effort for j in chain])
    for j in chain:
        if not (j.lower < j.upper and j.velocity > 0 and j.effort > 0):
            raise RobotModelError(f"robot.model: {path}: joint {j.name!r} needs <limit lower < upper, velocity > 0, effort > 0>")
    limits = Limits(position_lower=lower, position_upper=upper, velocity=vel,
                    acceleration=vel / 1.0, jerk=vel / 0.1, torque=eff)
    mid = tuple(float(0.5 * (lo + hi)) for lo, hi in zip(lower, upper))
    return RobotDescription(
        name=Path(path).stem, model_path=Path(path), format="urdf", joint_names=tuple(j.name for j in chain),
        limits=limits, home_q=mid, neutral_q=mid, link_bodies=(urdf.root, *(j.child for j in chain)),
        hand_bodies=tuple(hand), mount_body="chekhov_mount", tool_frame=tool, flange_frame=flange,
        locked=locked, urdf=urdf, unknown_limits=("acceleration", "jerk"))


def _rigid_below(urdf: Urdf, link: str, locked: Mapping[str, float]) -> list[str]:
    """Links held rigidly to ``link`` (fixed or locked joints), depth first."""
    out: list[str] = []
    for j in urdf.children(link):
        if j.type == "fixed" or j.name in locked:
            out.append(j.child)
            out.extend(_rigid_below(urdf, j.child, locked))
    return out


# ------------------------------------------------------------------------------------------ URDF reading


def _floats(text: str | None, n: int, default: tuple[float, ...], what: str) -> tuple[float, ...]:
    if text is None:
        return default
    try:
        vals = tuple(float(v) for v in text.split())
    except ValueError:
        raise RobotModelError(f"robot.model: {what}: expected {n} numbers, got {text!r}") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise RobotModelError(f"robot.model: {what}: expected {n} finite numbers, got {text!r}")
    return vals


def _origin(el: ET.Element | None, what: str) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    if el is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    x, y, z = _floats(el.get("xyz"), 3, (0.0, 0.0, 0.0), f"{what} origin xyz")  # _floats gives exactly n
    roll, pitch, yaw = _floats(el.get("rpy"), 3, (0.0, 0.0, 0.0), f"{what} origin rpy")
    return (x, y, z), (roll, pitch, yaw)


def resolve_uri(uri: str, urdf_path: Path, root: Path | None = None) -> Path:
    """A mesh filename: ``package://pkg/rest`` is looked up in the folders above the URDF (one named pkg, or one
    holding pkg; only those inside ``root`` when given), a relative path is taken from the URDF's folder,
    ``file://`` as given."""
    if uri.startswith("file://"):
        return Path(uri[7:])
    if uri.startswith("package://"):
        pkg, _, rest = uri[10:].partition("/")
        for folder in Path(urdf_path).resolve().parents:
            if root is not None and not _inside(folder, root):
                break
            for cand in (folder / rest, folder / pkg / rest) if folder.name == pkg else (folder / pkg / rest,):
                if cand.is_file():
                    return cand
        raise RobotModelError(f"robot.model: {urdf_path}: cannot find {uri!r} (no folder {pkg!r} above the URDF)")
    p = Path(uri)
    return p if p.is_absolute() else Path(urdf_path).parent / p


def parse_urdf(path: Path, folder: Path | None = None) -> Urdf:
    """Links, joints and the revolute chain of a URDF file (RobotModelError on anything unusable); with
    ``folder``, every mesh must resolve inside it."""
    try:
        root = ET.fromstring(Path(path).read_text(encoding="utf-8"))
    except OSError as err:
        raise RobotModelError(f"robot.model: cannot read {path} ({err.strerror})") from None
    except ET.ParseError as err:
        raise RobotModelError(f"robot.model: {path} is not valid XML ({err})") from None
    if root.tag != "robot":
        raise RobotModelError(f"robot.model: {path} is not a URDF (root <{root.tag}>)")
    links: dict[str, UrdfLink] = {}
    for el in root.findall("link"):
        name = el.get("name") or ""
        inertial = el.find("inertial")
        inertia: tuple[float, ...]  # ixx iyy izz ixy ixz iyz
        mass, com, inertia = 0.0, (0.0, 0.0, 0.0), (0.0,) * 6
        if inertial is not None:
            m = inertial.find("mass")
            mass = _floats(m.get("value") if m is not None else None, 1, (0.0,), f"link {name!r} mass")[0]
            xyz, rpy = _origin(inertial.find("origin"), f"link {name!r} inertial")
            com = xyz
            i_el = inertial.find("inertia")
            keys = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")
            vals = tuple(_floats(i_el.get(k) if i_el is not None else None, 1, (0.0,), f"link {name!r} {k}")[0]
                         for k in keys)
            inertia = _rotate_inertia(vals, rpy)
        cols = []
        for c in el.findall("collision"):
            xyz, rpy = _origin(c.find("origin"), f"link {name!r} collision")
            g = c.find("geometry")
            shape = g[0] if g is not None and len(g) else None
            if shape is None:
                raise RobotModelError(f"robot.model: {path}: link {name!r} has a <collision> without geometry")
            if shape.tag == "mesh":
                scale = _floats(shape.get("scale"), 3, (1.0, 1.0, 1.0), f"link {name!r} mesh scale")
                mesh = resolve_uri(shape.get("filename") or "", path, folder)
                if folder is not None and not _inside(mesh.resolve(), folder):
                    raise RobotModelError(f"robot.model: {path.name}: mesh {shape.get('filename')!r} of link {name!r} "
                                          "resolves outside the scene file's folder")
                cols.append(UrdfCollision(xyz, rpy, "mesh", scale, mesh))
            elif shape.tag == "box":
                cols.append(UrdfCollision(xyz, rpy, "box", _floats(shape.get("size"), 3, (), f"link {name!r} box size")))
            elif shape.tag == "cylinder":
                r = _floats(shape.get("radius"), 1, (), f"link {name!r} cylinder radius")
                h = _floats(shape.get("length"), 1, (), f"link {name!r} cylinder length")
                cols.append(UrdfCollision(xyz, rpy, "cylinder", r + h))
            elif shape.tag == "sphere":
                cols.append(UrdfCollision(xyz, rpy, "sphere", _floats(shape.get("radius"), 1, (), f"link {name!r} sphere radius")))
            else:
                raise RobotModelError(f"robot.model: {path}: link {name!r}: unknown collision shape <{shape.tag}>")
        links[name] = UrdfLink(name, mass, com, inertia, tuple(cols))
    joints = []
    for el in root.findall("joint"):
        name, jtype = el.get("name") or "", el.get("type") or ""
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None or parent.get("link") not in links or child.get("link") not in links:
            raise RobotModelError(f"robot.model: {path}: joint {name!r} needs a known <parent link> and <child link>")
        xyz, rpy = _origin(el.find("origin"), f"joint {name!r}")
        axis_el = el.find("axis")
        ax = _floats(axis_el.get("xyz") if axis_el is not None else None, 3, (1.0, 0.0, 0.0), f"joint {name!r} axis")
        axis = (ax[0], ax[1], ax[2])
        lim = el.find("limit")
        dyn = el.find("dynamics")

        def attr(node, key, default=0.0, _name=name):
            return _floats(node.get(key) if node is not None else None, 1, (default,), f"joint {_name!r} {key}")[0]

        joints.append(UrdfJoint(name, jtype, parent.get("link") or "", child.get("link") or "", xyz, rpy,
                                axis, attr(lim, "lower"), attr(lim, "upper"), attr(lim, "effort"),
                                attr(lim, "velocity"), attr(dyn, "damping"), attr(dyn, "friction")))
    children = {j.child for j in joints}
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise RobotModelError(f"robot.model: {path}: expected one root link, got {roots}")
    base_xyz, base_rpy = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    if roots[0] == "world":  # MuJoCo's name for its world body: a fixed joint from it places the real base
        below = [j for j in joints if j.parent == "world"]
        if len(below) != 1 or below[0].type != "fixed" or links["world"].mass > 0 or links["world"].collisions:
            raise RobotModelError(f"robot.model: {path}: a link named 'world' must be empty and hold the arm "
                                  "by one fixed joint")
        base_xyz, base_rpy = below[0].xyz, below[0].rpy
        joints = [j for j in joints if j is not below[0]]
        del links["world"]
        roots = [below[0].child]
    chain: list[UrdfJoint] = []
    link = roots[0]
    while True:  # follow the revolute joints down; fixed joints in between are allowed
        movable = [j for j in _descend(joints, link) if j.type in ("revolute", "continuous")]
        if not movable:
            break
        if len(movable) > 1:
            raise RobotModelError(f"robot.model: {path}: the chain branches below {link!r} "
                                  f"({', '.join(j.name for j in movable)}); one serial arm is needed")
        chain.append(movable[0])
        link = movable[0].child
    for j in chain:
        if j.type == "continuous":
            raise RobotModelError(f"robot.model: {path}: joint {j.name!r} is continuous; joint limits are needed")
    return Urdf(root.get("name") or Path(path).stem, links, tuple(joints), roots[0], tuple(chain), base_xyz, base_rpy)


def _descend(joints, link: str) -> list[UrdfJoint]:
    """Joints below ``link``, through the fixed joints under it (the first movable joint of each branch)."""
    out: list[UrdfJoint] = []
    for j in joints:
        if j.parent == link:
            out.extend(_descend(joints, j.child) if j.type == "fixed" else [j])
    return out


def rpy_matrix(rpy) -> np.ndarray:
    """URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _rotate_inertia(vals: tuple[float, ...], rpy) -> tuple[float, ...]:
    ixx, iyy, izz, ixy, ixz, iyz = vals
    if not any(rpy):
        return vals
    I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    R = rpy_matrix(rpy)
    J = R @ I @ R.T
    return (float(J[0, 0]), float(J[1, 1]), float(J[2, 2]), float(J[0, 1]), float(J[0, 2]), float(J[1, 2]))
