"""The robot's MJCF text: read the asset, apply the mount pose and limits, and keep every number exact.

The mount and limits are written into the XML *text* (full ``repr`` precision) rather than through
``MjSpec.to_xml()``, because MuJoCo 4.0.1 writes only 6 significant digits (a mount at x = 1.23456789
came back as 1.23457) and re-expresses ``fullinertia`` as rounded principal axes. MuJoCo compiles this
text directly and pinocchio reads the same text from a file, so both always see identical numbers.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ._checks import NDOF
from .limits import Limits

DEFAULT_MJCF_PATH = Path(__file__).resolve().parents[2] / "assets" / "wam" / "wam.xml"
BASE_BODY = "wam_base"
JOINT_NAMES = tuple(f"j{i}" for i in range(1, NDOF + 1))
ACTUATOR_NAMES = tuple(f"act_{j}" for j in JOINT_NAMES)
REQUIRED_SITES = ("flange", "tool")


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _parse(text: str, source: str) -> ET.Element:
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    try:
        return ET.fromstring(text, parser=parser)
    except ET.ParseError as err:
        raise ValueError(f"mjcf_path: {source} is not valid XML ({err})") from None


def _named(root: ET.Element, tag: str, name: str, source: str) -> ET.Element:
    node = root.find(f".//{tag}[@name='{name}']")
    if node is None:
        raise ValueError(f"mjcf_path: {source} has no <{tag} name=\"{name}\">")
    return node


def robot_xml(
    mjcf_path: Path,
    limits: Limits,
    mount_position: np.ndarray | None = None,
    mount_yaw: float | None = None,
) -> str:
    """The MJCF text of the robot alone: the asset with the mount pose and ``limits`` written in.

    Joint ranges become the position limits and actuator ctrlranges the torque limits, so MuJoCo,
    pinocchio and the planner agree on them. ``None`` keeps the asset's mount position / yaw.
    """
    path = Path(mjcf_path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ValueError(f"mjcf_path: cannot read {path} ({err.strerror})") from None
    root = _parse(text, str(path))
    compiler = root.find("compiler")
    if compiler is None or compiler.get("angle") != "radian":
        raise ValueError(f'mjcf_path: {path} must declare <compiler angle="radian"/> (MJCF defaults to degrees)')
    base = _named(root, "body", BASE_BODY, str(path))
    if mount_position is not None:
        base.set("pos", _fmt(mount_position))
    if mount_yaw is not None:
        for attr in ("quat", "euler", "axisangle", "xyaxes", "zaxis"):
            base.attrib.pop(attr, None)
        base.set("quat", _fmt((math.cos(mount_yaw / 2.0), 0.0, 0.0, math.sin(mount_yaw / 2.0))))
    for i, name in enumerate(JOINT_NAMES):
        _named(root, "joint", name, str(path)).set(
            "range", _fmt((limits.position_lower[i], limits.position_upper[i]))
        )
    for i, name in enumerate(ACTUATOR_NAMES):
        _named(root, "motor", name, str(path)).set("ctrlrange", _fmt((-limits.torque[i], limits.torque[i])))
    for name in REQUIRED_SITES:
        _named(root, "site", name, str(path))
    return ET.tostring(root, encoding="unicode")
