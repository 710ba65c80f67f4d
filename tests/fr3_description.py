"""How tatic's FR3 URDF (models/robots/fr3/fr3.urdf) is made from Franka's published description
(franka_description, Apache-2.0, as shipped in franky-sim's assets/fr3.urdf), so that a test
can remake it and compare: the shipped file is exactly this transformation of that one.

Changes, and why: visual and collision meshes removed (tatic ships no meshes and nothing reads
them; contact geometry is in fr3.tatic.json); the massless accelerometer frames removed (no
effect on dynamics); the two finger joints made fixed at their zero (closed) position, so that
the arm chain has the FR3's 7 joints and the hand with its fingers is one rigid payload.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

HEADER = (
    "\n  tatic's FR3: Franka Robotics' franka_description (robots/fr3, Apache-2.0, Copyright 2023\n"
    "  Franka Robotics GmbH), as shipped in franky-sim 1.0.4 (assets/fr3.urdf), changed by tatic:\n"
    "  visual/collision meshes and the massless accelerometer frames removed, finger joints\n"
    "  fixed at 0 (closed). Made by tests/fr3_description.py; see README.md here.\n  ")


def make_fr3_urdf(source: Path) -> str:
    root = ET.parse(source).getroot()
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
        if "accelerometer" in link.get("name", ""):
            root.remove(link)
    for joint in root.findall("joint"):
        if "accelerometer" in joint.get("name", ""):
            root.remove(joint)
        elif joint.get("name", "").startswith("fr3_finger_joint"):
            joint.set("type", "fixed")
            for tag in ("axis", "limit", "dynamics", "mimic"):
                for el in joint.findall(tag):
                    joint.remove(el)
    ET.indent(root, space="  ")
    body = ET.tostring(root, encoding="unicode")
    return f'<?xml version="1.0"?>\n<!--{HEADER}-->\n{body}\n'
