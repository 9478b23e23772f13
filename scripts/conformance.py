"""Steps Limber's MJCF models with the official MuJoCo Python bindings, for envs/tests/conformance.rs.

Reads a JSON job on stdin: {"xml", "key", "perturbation", "qpos", "qvel", "ctrl": [[...], ...]}.
Applies the perturbation with its own code (an independent check of envs::env::Env::apply), then per
step sets ctrl, calls mj_step, then mj_kinematics and mj_comPos (as Limber does), and prints
{"qpos": [[...]], "qvel": [[...]]} with the state after every step.
"""
import json
import sys

import mujoco
import numpy as np


def apply(m, d, p):
    kind = p["kind"]
    if kind == "terrain":
        # elevations are given by the job (computed by Terrain::elevations), tiled over rows
        h = m.hfield("terrain")
        nrow, ncol = int(m.hfield_nrow[h.id]), int(m.hfield_ncol[h.id])
        prof = np.asarray(p["elevations"], dtype=np.float64) / m.hfield_size[h.id][2]
        adr = int(m.hfield_adr[h.id])
        m.hfield_data[adr:adr + nrow * ncol] = np.tile(prof.astype(np.float32), nrow)
    elif kind == "pier_blocks":
        for b, (damp, fric) in enumerate(zip(p["damping"], p["friction"])):
            m.dof_damping[m.joint(f"block_{b}").dofadr[0]] = damp
            m.geom_friction[m.geom(f"block_{b}").id][0] = fric
    elif kind == "crippled_leg" and p["shrink"]:
        names = [["left_leg_geom", "left_ankle_geom"], ["right_leg_geom", "right_ankle_geom"],
                 ["third_leg_geom", "third_ankle_geom"], ["fourth_leg_geom", "fourth_ankle_geom"]][p["leg"]]
        thigh, ankle = (m.geom(n).id for n in names)
        for g in (thigh, ankle):
            m.geom_size[g][:2] /= 2
        m.geom_pos[ankle] = m.geom_pos[thigh]
    elif kind == "object_force":
        body = m.body("object").id
        d.xfrc_applied[body] = [0, 0, -m.body_mass[body] * p["g"], 0, 0, 0]


def main():
    job = json.load(sys.stdin)
    m = mujoco.MjModel.from_xml_path(job["xml"])
    d = mujoco.MjData(m)
    if job["key"] is not None:
        mujoco.mj_resetDataKeyframe(m, d, m.key(job["key"]).id)
    apply(m, d, job["perturbation"])
    d.qpos[:] = job["qpos"]
    d.qvel[:] = job["qvel"]
    qpos, qvel = [], []
    for ctrl in job["ctrl"]:
        d.ctrl[:] = ctrl
        mujoco.mj_step(m, d)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        qpos.append(d.qpos.tolist())
        qvel.append(d.qvel.tolist())
    json.dump({"version": mujoco.__version__, "qpos": qpos, "qvel": qvel}, sys.stdout)


if __name__ == "__main__":
    main()
