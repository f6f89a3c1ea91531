"""The closest model MuJoCo can express, for timing against.

MuJoCo has no nonholonomic rolling constraint and no closed kinematic loops in its tree, so
the wheel rolls on a plane by frictional contact (a cylinder, pyramidal cone, no slip as long
as friction holds), and each knee is closed by a `connect` equality constraint (solved softly,
so it drifts: `constraint_violation` reports by how much). Body, thighs, shanks, turntable
and Table 1's masses and inertias are the paper's; the pedal cranks are fixed to the wheel;
joint damping stands in for viscous friction. Table 1's wheel inertia (0.014, 0.029,
0.014) breaks the triangle inequality MuJoCo enforces, so `balanceinertia` adjusts it.
RK4, dt = 1e-3, one thread.
"""

from __future__ import annotations

import time

import numpy as np

import unicycle


def mjcf(params: unicycle.Params | None = None, dt: float = 1e-3) -> str:
    p = params or unicycle.Params()
    q = unicycle.Model(p).assemble()
    th1, th2 = q[6], q[7]   # knees closed at psi = beta = 0 (MuJoCo's qpos0)
    th3, th4 = q[8], q[9]

    def inertial(mass, com, I):
        return (f'<inertial pos="{com}" mass="{mass}" '
                f'diaginertia="{max(I[0], 1e-7)} {max(I[1], 1e-7)} {max(I[2], 1e-7)}"/>')

    def thigh(name, th):
        return f"""
        <body name="{name}" pos="0 0 {p.e1}" axisangle="0 1 0 {th}">
          <joint name="{name}" type="hinge" axis="0 1 0" damping="{p.f_th1}"/>
          {inertial(p.m_1, f"{p.e2} 0 0", p.I_1)}
          <geom type="capsule" fromto="0 0 0 {2 * p.e2} 0 0" size="0.01" contype="0"
                conaffinity="0" mass="0"/>
          <site name="{name}_knee" pos="{2 * p.e2} 0 0"/>
        </body>"""

    def shank(name, x, th):
        return f"""
      <body name="{name}" pos="{x} 0 0" axisangle="0 1 0 {th}">
        <joint name="{name}" type="hinge" axis="0 1 0" damping="{p.f_th2}"/>
        {inertial(p.m_2, f"0 0 {p.e4}", p.I_2)}
        <geom type="capsule" fromto="0 0 0 0 0 {2 * p.e4}" size="0.01" contype="0"
              conaffinity="0" mass="0"/>
        <site name="{name}_knee" pos="0 0 {2 * p.e4}"/>
      </body>"""

    return f"""
<mujoco model="unicycle">
  <compiler angle="radian" balanceinertia="true"/>
  <option timestep="{dt}" integrator="RK4" gravity="0 0 {-p.g}" cone="pyramidal"/>
  <worldbody>
    <geom name="floor" type="plane" size="50 50 0.1" friction="1.5 0.005 0.0001"/>
    <body name="wheel" pos="0 0 {p.r_w}">
      <freejoint name="root"/>
      {inertial(p.m_w, "0 0 0", p.I_w)}
      <geom type="cylinder" size="{p.r_w} 0.01" quat="0.70710678 0.70710678 0 0"
            friction="1.5 0.005 0.0001" mass="0"/>
      <body name="body">
        <joint name="beta" type="hinge" axis="0 1 0" damping="{p.f_beta}"/>
        {inertial(p.m_b, f"0 0 {p.e5}", p.I_b)}
        <geom type="capsule" fromto="0 0 0.05 0 0 {p.e6}" size="0.02" contype="0"
              conaffinity="0" mass="0"/>
        <body name="turntable" pos="0 0 {p.e6}">
          <joint name="eta" type="hinge" axis="0 0 1" damping="{p.f_eta}"/>
          {inertial(p.m_t, "0 0 0", p.I_t)}
          <geom type="cylinder" size="{p.r_t} 0.01" contype="0" conaffinity="0" mass="0"/>
        </body>{thigh("thigh_r", th1)}{thigh("thigh_l", th3)}
      </body>{shank("shank_r", p.e3, th2)}{shank("shank_l", -p.e3, th4)}
    </body>
  </worldbody>
  <equality>
    <connect body1="thigh_r" body2="shank_r" anchor="{2 * p.e2} 0 0"/>
    <connect body1="thigh_l" body2="shank_l" anchor="{2 * p.e2} 0 0"/>
  </equality>
  <actuator>
    <motor joint="beta" gear="-1"/>
    <motor joint="shank_r"/>
    <motor joint="shank_l"/>
    <motor joint="eta"/>
  </actuator>
</mujoco>"""


def make(params=None, dt=1e-3, tilt=0.01):
    import mujoco
    model = mujoco.MjModel.from_xml_string(mjcf(params, dt))
    data = mujoco.MjData(model)
    # a small roll (a pitch would open the knees: they are assembled at beta = 0)
    data.qpos[3:7] = [np.cos(tilt / 2), np.sin(tilt / 2), 0, 0]
    mujoco.mj_forward(model, data)
    return model, data


def constraint_violation(model, data):
    """Largest knee gap (m) between the thigh's and the shank's knee sites."""
    gaps = []
    for side in ("r", "l"):
        a = data.site(f"thigh_{side}_knee").xpos
        b = data.site(f"shank_{side}_knee").xpos
        gaps.append(np.linalg.norm(a - b))
    return max(gaps)


def run(seconds=1.0, torque=(0.5, 0.0, 0.0, 0.2)):
    """(us per mj_step, knee gap after `seconds`, wheel height drift) on one core."""
    import mujoco
    model, data = make()
    data.ctrl[:] = torque
    steps = round(seconds / model.opt.timestep)
    t = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    us = (time.perf_counter() - t) / steps * 1e6
    return us, constraint_violation(model, data)


def rollout_us(nbatch=64, nstep=200):
    """us per env-step of mujoco.rollout over nbatch initial states, one thread."""
    import mujoco
    from mujoco import rollout
    model, data = make()
    size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state = np.zeros(size)
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    init = np.tile(state, (nbatch, 1))
    ctrl = np.zeros((nbatch, nstep, model.nu))
    rollout.rollout(model, data, init, ctrl)  # warm up
    t = time.perf_counter()
    rollout.rollout(model, data, init, ctrl)
    return (time.perf_counter() - t) / (nbatch * nstep) * 1e6
