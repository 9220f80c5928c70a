"""MJCF variants of the packaged Go2, written as another team would: for the robot loader's tests.

:func:`menagerie_like` keeps the physics and changes how the file says it: the free joint has no
name, there are no foot sites and no floor, the actuators come in another order, every body's
inertia is given in a rotated frame (quat + permuted diaginertia: the same inertia), and,
optionally, the motors are position servos with a force range, or the legs and joints follow
another naming (ANYmal's LF/RF/LH/RH and HAA/HFE/KFE).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

from quad.robot.model import mjcf_path

ANYMAL_LEGS = {"FL": "LF", "FR": "RF", "RL": "LH", "RR": "RH"}
ANYMAL_PARTS = {"hip": "HAA", "thigh": "HFE", "calf": "KFE"}
_QUAT_Z90 = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))
"""A frame turned 90 degrees about z: its x axis is the body's y, its y axis the body's -x."""


def go2_tree() -> ET.ElementTree:
    return ET.parse(mjcf_path())


def _rename_joint(name: str, legs: dict, parts: dict) -> str:
    leg, part, _ = name.split("_")
    return f"{legs[leg]}_{parts[part]}_joint"


def menagerie_like(out: Path, *, servos: bool = False, anymal_names: bool = False) -> Path:
    """Write the variant (module docstring) to ``out`` and return it."""
    tree = go2_tree()
    root = tree.getroot()
    world = root.find("worldbody")
    for geom in list(world.findall("geom")):
        if geom.get("type") == "plane":
            world.remove(geom)                        # no floor: a robot description without a scene
    trunk = world.find("body")
    trunk.find("freejoint").attrib.pop("name")
    for body in trunk.iter("body"):
        for site in list(body.findall("site")):
            if site.get("name", "").endswith("_foot"):
                body.remove(site)
    for inertial in trunk.iter("inertial"):
        if inertial.get("quat") is None:             # rotated frame: the same inertia, other numbers
            ixx, iyy, izz = inertial.get("diaginertia").split()
            inertial.set("quat", " ".join(f"{v:.17g}" for v in _QUAT_Z90))
            inertial.set("diaginertia", f"{iyy} {ixx} {izz}")
    actuator = root.find("actuator")
    motors = list(actuator)
    for m in motors:
        actuator.remove(m)
    defaults = {d.get("class"): d.find("motor") for d in root.find("default").iter("default") if d.get("class")}
    for m in motors[::-1]:                            # another order
        if servos:                                    # position servos with the motors' torque range
            limit = defaults[m.get("class")].get("ctrlrange")
            servo = ET.SubElement(actuator, "position", name=m.get("name"), joint=m.get("joint"), kp="30",
                                  kv="1", forcerange=limit, ctrlrange="-3 3")
            servo.set("class", m.get("class"))
        else:
            actuator.append(m)
    if anymal_names:
        for joint in trunk.iter("joint"):
            joint.set("name", _rename_joint(joint.get("name"), ANYMAL_LEGS, ANYMAL_PARTS))
        for a in actuator:
            a.set("joint", _rename_joint(a.get("joint"), ANYMAL_LEGS, ANYMAL_PARTS))
    root.remove(root.find("keyframe"))
    tree.write(out)
    return out


def edited(out: Path, edit) -> Path:
    """The packaged Go2 with ``edit(root)`` applied (a broken model for the error tests)."""
    tree = go2_tree()
    edit(tree.getroot())
    tree.write(out)
    return out


def split_with_include(folder: Path) -> tuple[Path, Path]:
    """The packaged Go2 as two files in ``folder``: ``go2.xml``, whose actuators are an
    ``<include file="parts/actuators.xml"/>``, and that included file. Returns (main, included)."""
    tree = go2_tree()
    root = tree.getroot()
    actuator = root.find("actuator")
    at = list(root).index(actuator)
    root.remove(actuator)
    root.insert(at, ET.Element("include", file="parts/actuators.xml"))
    (folder / "parts").mkdir(parents=True, exist_ok=True)
    included = folder / "parts" / "actuators.xml"
    wrapper = ET.Element("mujoco")
    wrapper.append(actuator)
    ET.ElementTree(wrapper).write(included)
    main = folder / "go2.xml"
    tree.write(main)
    return main, included
