"""URDFs the tests write themselves, of structures unlike the Panda's."""

from __future__ import annotations

from pathlib import Path

# 6 DoF: link offsets, a prismatic joint, an unaligned continuous axis, a fixed tool and a
# side branch whose revolute joint is locked (the longest chain wins).
ARM6 = (Path(__file__).parent / "data" / "arm6.urdf").read_text()


def _link(name: str, mass: float, com: str, rpy: str, inertia: str) -> str:
    ixx, ixy, ixz, iyy, iyz, izz = inertia.split()
    return (
        f'<link name="{name}"><inertial><origin xyz="{com}" rpy="{rpy}"/>'
        f'<mass value="{mass}"/><inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" '
        f'iyz="{iyz}" izz="{izz}"/></inertial></link>'
    )


def _joint(name: str, kind: str, parent: str, child: str, xyz: str, rpy: str, axis: str) -> str:
    limit = '<limit lower="-3" upper="3" effort="50" velocity="3"/>' if kind != "fixed" else ""
    ax = f'<axis xyz="{axis}"/>' if kind != "fixed" else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="{rpy}"/>{ax}{limit}</joint>'
    )


# 4 DoF gantry-SCARA: two prismatic joints first, a chain of fixed links merged in between,
# gravity along a non-axis direction is set by the tests.
GANTRY4 = "<robot name='gantry4'>" + "".join(
    [
        '<link name="world_base"/>',
        _link("carriage_x", 5.0, "0.1 0 0.05", "0 0 0", "0.05 0 0 0.08 0 0.06"),
        _link("carriage_y", 3.0, "0 0.05 0.02", "0.2 0 0", "0.03 0.001 0 0.02 0 0.03"),
        _link("spacer_a", 0.5, "0 0 0.05", "0 0 0", "0.001 0 0 0.001 0 0.0005"),
        _link("spacer_b", 0.4, "0.02 0 0.02", "0 0.3 0", "0.001 0 0 0.0008 0 0.0005"),
        _link("arm_1", 2.0, "0.2 0 0", "0 0 0.1", "0.004 0 0.0002 0.03 0 0.03"),
        _link("arm_2", 1.2, "0.15 0.01 0", "0 0 0", "0.002 0 0 0.015 0.0001 0.015"),
        _link("flange", 0.2, "0 0 0.02", "0 0 0", "0.0002 0 0 0.0002 0 0.0001"),
        _joint("px", "prismatic", "world_base", "carriage_x", "0 0 0.5", "0 0 0", "1 0 0"),
        _joint("py", "prismatic", "carriage_x", "carriage_y", "0 0 0.1", "0 0 0.3", "0 1 0"),
        _joint("fa", "fixed", "carriage_y", "spacer_a", "0 0 0.05", "0.1 0 0", ""),
        _joint("fb", "fixed", "spacer_a", "spacer_b", "0 0.02 0.1", "0 0 0.5", ""),
        _joint("r1", "revolute", "spacer_b", "arm_1", "0 0 0.05", "0 0 0", "0 0 1"),
        _joint("r2", "continuous", "arm_1", "arm_2", "0.4 0 0", "0.2 0 0", "0 0.1 1"),
        _joint("ff", "fixed", "arm_2", "flange", "0.3 0 -0.05", "3.14159 0 0", ""),
    ]
) + "</robot>"
