"""The MuJoCo scene: the shared Panda URDF, a table, layout markers, impedance actuators.

The arm comes from the same URDF that tatic_core loads; the simulator then deliberately differs
from that model (friction, link masses and COMs, armature, an unknown payload) so the
estimator's residual carries realistic model error. See docs/dataset.md, "Robot".
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from tatic.sim.config import GeneratorConfig
from tatic.sim.robot_files import ARM_JOINTS, ARM_LINKS, RobotFiles, load_robot_files

TCP_OFFSET = 0.1034  # m along the hand z axis: Franka hand's nominal TCP
READY_Q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
MAX_COMPONENTS = 12


@dataclass
class Scene:
    model: mujoco.MjModel
    files: RobotFiles
    link_body: NDArray[np.int64]  # body id of panda_link1..7
    tcp_site: int
    component_mocap: NDArray[np.int64]  # mocap ids of the component markers
    goal_mocap: NDArray[np.int64]  # two candidate goals
    hw_mocap: int  # operation-space hemisphere centre
    hw_geom: int
    # What the simulator really uses vs. the estimator model, for the record.
    mismatch: dict[str, list[float]]


def _add_marker(spec: mujoco.MjSpec, name: str, gtype: mujoco.mjtGeom, size: list[float],
                rgba: list[float]) -> mujoco.MjsBody:
    body = spec.worldbody.add_body()
    body.name = name
    body.mocap = True
    g = body.add_geom()
    g.name = name + "_geom"
    g.type = gtype
    g.size = size + [0.0] * (3 - len(size))
    g.rgba = rgba
    g.contype = 0
    g.conaffinity = 0
    return body


# The per-sample record in mjData.sensordata (build_scene's sensors, in their order).
SENSOR_SLICES = {"q": slice(0, 7), "qd": slice(7, 14), "ee_pos": slice(14, 17),
                 "ee_axes": slice(17, 26), "tau": slice(26, 33)}
N_SENSORDATA = 33


def build_scene(cfg: GeneratorConfig) -> Scene:
    files = load_robot_files(cfg.robot.urdf or None)
    spec = mujoco.MjSpec.from_file(str(files.urdf))
    spec.option.timestep = cfg.robot.timestep
    # implicitfast integrates the impedance damping implicitly: stable at 1 kHz even for the
    # light wrist, where explicit Euler with these gains would ring.
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # No collisions: the human's hand is an applied force, not a body, and the nominal paths
    # stay clear of the table; skipping collision detection keeps the sim far above real time.
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT

    mm = cfg.mismatch
    rng = np.random.default_rng(mm.seed)
    fs = mm.friction_scale
    visc = files.viscous * rng.uniform(fs[0], fs[1], 7)
    coul = files.coulomb * rng.uniform(fs[0], fs[1], 7)
    mass_scale = 1.0 + mm.mass_scale_std * rng.standard_normal(7)
    com_off = mm.com_offset_std * rng.standard_normal((7, 3))

    for b in spec.bodies:
        if b.name in ARM_LINKS or b.name == "panda_hand":
            # Gravity compensation as the robot's controller does it, routed through the
            # actuators (actgravcomp) so it is part of the torque the joint applies and measures.
            b.gravcomp = 1.0
    for i, name in enumerate(ARM_JOINTS):
        j = spec.joint(name)
        j.actgravcomp = True
        # Link-side friction acts between sensor and link, so the sensor sees it; the
        # estimator models it smoothly (tanh), the sim as MuJoCo's hard Coulomb + viscous.
        j.damping = [float(visc[i]), 0.0, 0.0]
        j.frictionloss = float(coul[i])
        j.armature = float(mm.armature[i])

    hand = spec.body("panda_hand")
    tcp = hand.add_site()
    tcp.name = "tcp"
    tcp.pos = [0.0, 0.0, TCP_OFFSET]
    if mm.payload_mass > 0:
        pl = hand.add_body()
        pl.name = "payload"
        pl.pos = list(mm.payload_offset)
        pl.mass = mm.payload_mass
        r2 = 0.03**2 * mm.payload_mass * 0.4
        pl.inertia = [r2, r2, r2]
        pl.explicitinertial = True  # no geoms: the inertial must be taken as given

    for i, name in enumerate(ARM_JOINTS):
        a = spec.add_actuator()
        a.name = f"stiffness{i + 1}"
        a.target = name
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_position(kp=cfg.robot.stiffness[i])
    for i, name in enumerate(ARM_JOINTS):
        a = spec.add_actuator()
        a.name = f"damping{i + 1}"
        a.target = name
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_velocity(kv=cfg.robot.damping[i])

    # What an episode records per sample, as sensors: the step computes them at the stage
    # each belongs to (positions and the TCP pose before integrating, the actuator torque
    # after it is applied), so the recorder copies one array per step instead of five.
    # Passive: no sensor feeds back into the physics. Layout: SENSOR_SLICES.
    for kind, names in ((mujoco.mjtSensor.mjSENS_JOINTPOS, ARM_JOINTS),
                        (mujoco.mjtSensor.mjSENS_JOINTVEL, ARM_JOINTS)):
        for name in names:
            sn = spec.add_sensor()
            sn.type, sn.objtype, sn.objname = kind, mujoco.mjtObj.mjOBJ_JOINT, name
    # (The TCP's orientation as the three axes of its frame, copies of site_xmat's columns:
    # MuJoCo's framequat sensor composes body and site quaternions, which differs in the last
    # bit from the quaternion of site_xmat that episodes have always recorded.)
    for kind in (mujoco.mjtSensor.mjSENS_FRAMEPOS, mujoco.mjtSensor.mjSENS_FRAMEXAXIS,
                 mujoco.mjtSensor.mjSENS_FRAMEYAXIS, mujoco.mjtSensor.mjSENS_FRAMEZAXIS):
        sn = spec.add_sensor()
        sn.type, sn.objtype, sn.objname = kind, mujoco.mjtObj.mjOBJ_SITE, "tcp"
    for name in ARM_JOINTS:
        sn = spec.add_sensor()
        sn.type, sn.objtype, sn.objname = (mujoco.mjtSensor.mjSENS_JOINTACTFRC,
                                           mujoco.mjtObj.mjOBJ_JOINT, name)

    table = spec.worldbody.add_geom()
    table.name = "table"
    table.type = mujoco.mjtGeom.mjGEOM_BOX
    table.size = [0.8, 0.8, 0.02]
    table.pos = [0.4, 0.0, -0.02]
    table.rgba = [0.6, 0.5, 0.4, 1.0]
    table.contype = 0
    table.conaffinity = 0
    for k in range(MAX_COMPONENTS):
        _add_marker(spec, f"component{k}", mujoco.mjtGeom.mjGEOM_BOX, [0.04, 0.025, 0.015],
                    [0.2, 0.4, 0.8, 1.0])
    for k in range(2):
        _add_marker(spec, f"goal{k}", mujoco.mjtGeom.mjGEOM_SPHERE, [0.02],
                    [0.1, 0.8, 0.1, 0.8] if k == 0 else [0.8, 0.6, 0.1, 0.8])
    _add_marker(spec, "human_space", mujoco.mjtGeom.mjGEOM_SPHERE, [0.2], [1.0, 0.3, 0.3, 0.15])

    model = spec.compile()
    link_body = np.array([model.body(n).id for n in ARM_LINKS])
    for i, bid in enumerate(link_body):
        model.body_mass[bid] *= mass_scale[i]
        model.body_inertia[bid] *= mass_scale[i]
        model.body_ipos[bid] += com_off[i]
    mujoco.mj_setConst(model, mujoco.MjData(model))

    def mocap(name: str) -> int:
        return int(model.body_mocapid[model.body(name).id])

    return Scene(
        model=model,
        files=files,
        link_body=link_body,
        tcp_site=model.site("tcp").id,
        component_mocap=np.array([mocap(f"component{k}") for k in range(MAX_COMPONENTS)]),
        goal_mocap=np.array([mocap(f"goal{k}") for k in range(2)]),
        hw_mocap=mocap("human_space"),
        hw_geom=model.geom("human_space_geom").id,
        mismatch={
            "viscous": visc.tolist(),
            "coulomb": coul.tolist(),
            "mass_scale": mass_scale.tolist(),
            "com_offset": com_off.tolist(),
            "armature": list(mm.armature),
            "payload_mass": [mm.payload_mass],
        },
    )
