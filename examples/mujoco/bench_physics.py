"""MuJoCo's side of `dpl bench physics` (and, with --render, of `dpl bench render`).

The same scene as the testbed's physics benchmark, built in MuJoCo from the testbed's own
files: the Panda from assets/panda/panda.urdf (its primitive collision shapes and inertias),
the default table (1.2 x 1.0 x 0.05 m, top at z = 0, centred at x = 0.35) and a 5 cm,
0.1 kg cube at (0.45, 0, 0.025); position servos with the testbed's gains (kp
4500/4500/3500/3500/2000/2000/2000 N m/rad, kv = kp/10, torque limits 87/12 N m, armature
0.1 kg m^2; fingers kp 800 N/m, kv 80, 70 N); dt 2 ms; the arm tracking the benchmark's
joint-space sinusoid from the ready pose; 200 warm-up steps, then the timed steps, one
thread.

    python examples/mujoco/bench_physics.py [--steps 20000] [--json]
    MUJOCO_GL=egl python examples/mujoco/bench_physics.py --render [--frames 400]

Not part of the tests: it needs `pip install mujoco` (and, for --render, an EGL or OSMesa
driver). Results and the machine are in docs/performance.md.
"""

import argparse
import json
import math
import os
import sys
import time

import mujoco
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from machine import machine  # noqa: E402  (examples/machine.py)

ROOT = os.path.normpath(os.path.join(os.path.dirname(__file__), "..", ".."))
URDF = os.path.join(ROOT, "assets", "panda", "panda.urdf")
READY = [0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4]
KP = [4500.0, 4500.0, 3500.0, 3500.0, 2000.0, 2000.0, 2000.0]
EFFORT = [87.0] * 4 + [12.0] * 3
FINGER = ("panda_finger_joint1", "panda_finger_joint2")
DT = 0.002


def scene():
    """The benchmark scene as a compiled MjModel."""
    spec = mujoco.MjSpec.from_file(URDF)
    spec.option.timestep = DT
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    world = spec.worldbody
    world.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.6, 0.5, 0.025],
        pos=[0.35, 0.0, -0.025],
        friction=[1.0, 0.005, 0.0001],
    )
    cube = world.add_body(name="cube", pos=[0.45, 0.0, 0.025])
    cube.add_freejoint()
    cube.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.025] * 3, mass=0.1)
    world.add_light(pos=[0.5, 0.0, 2.0], dir=[0.0, 0.0, -1.0], castshadow=True)
    world.add_camera(name="task", pos=[1.3, 0.0, 0.9], xyaxes=[0, 1, 0, -0.55, 0, 0.83])
    for i in range(7):
        name = f"panda_joint{i + 1}"
        spec.joint(name).armature = 0.1
        spec.add_actuator(
            name=name,
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
        ).set_to_position(kp=KP[i], kv=KP[i] / 10.0)
        act = spec.actuator(name)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-EFFORT[i], EFFORT[i]]
    for name in FINGER:
        spec.add_actuator(
            name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT
        ).set_to_position(kp=800.0, kv=80.0)
        act = spec.actuator(name)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-70.0, 70.0]
    return spec.compile()


def command(data, t):
    """The testbed benchmark's joint-space sinusoid around the ready pose; fingers open."""
    q = list(READY)
    q[0] += 0.3 * math.sin(t * 1.5)
    q[1] += 0.15 * math.sin(t * 2.0)
    q[3] += 0.15 * math.cos(t * 2.0) - 0.15
    data.ctrl[:7] = q
    data.ctrl[7:9] = 0.04


def physics(steps):
    model = scene()
    data = mujoco.MjData(model)
    for i in range(7):
        data.qpos[model.joint(f"panda_joint{i + 1}").qposadr[0]] = READY[i]
    for _ in range(200):
        command(data, data.time)
        mujoco.mj_step(model, data)
    start = time.perf_counter()
    for _ in range(steps):
        command(data, data.time)
        mujoco.mj_step(model, data)
    wall = time.perf_counter() - start
    arm = [model.joint(f"panda_joint{i + 1}").qposadr[0] for i in range(7)]
    cube = data.body("cube").xpos
    return {
        "engine": f"mujoco {mujoco.__version__}",
        "steps_per_second": steps / wall,
        "dt": DT,
        "steps": steps,
        "contacts": int(data.ncon),
        "tracking_error_rad": float(np.max(np.abs(data.qpos[arm] - data.ctrl[:7]))),
        "cube_height_m": float(cube[2]),
        "dofs": int(model.nv),
    }


def render(frames, shadows, msaa):
    """Frames per second at 64x64 from the task camera, the arm moving between frames."""
    model = scene()
    model.vis.quality.offsamples = 4 if msaa else 0
    if not shadows:
        model.light_castshadow[:] = 0
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, 64, 64)
    for i in range(7):
        data.qpos[model.joint(f"panda_joint{i + 1}").qposadr[0]] = READY[i]
    mujoco.mj_forward(model, data)
    renderer.update_scene(data, camera="task")
    renderer.render()
    start = time.perf_counter()
    for k in range(frames):
        data.qpos[0] = 0.3 * math.sin(0.01 * k)
        mujoco.mj_kinematics(model, data)
        renderer.update_scene(data, camera="task")
        renderer.render()
    wall = time.perf_counter() - start
    return {"shadows": shadows, "msaa": 4 if msaa else 1, "frames_per_second": frames / wall}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--render", action="store_true")
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if a.render:
        out = {
            "engine": f"mujoco {mujoco.__version__}",
            "gl": os.environ.get("MUJOCO_GL", "default"),
            "rows": [render(a.frames, s, m) for s in (True, False) for m in (True, False)],
        }
    else:
        out = physics(a.steps)
    out["machine"] = machine()
    print(json.dumps(out) if a.json else json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
