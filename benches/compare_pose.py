"""Full pose: the quaternion DMP against movement_primitives' CartesianDMP (``compare.py pose``).

Fit + rollout of an orientation path (unit quaternions at dt = 10 ms, movement_primitives'
default, with its int_dt = 1 ms Euler sub-steps: 10 per output step) with 10 and 50 basis
functions, in the same configuration on both sides (their rollouts agree within 1e-6,
tests/test_pose.py):

- rotation part: movement_primitives' ``dmp_quaternion_imitation`` + ``dmp_open_loop_quaternion``
  (its compiled ``dmp_step_quaternion``) against lfd's quaternion DMP (``_core.qdmp_fit`` +
  ``QDmpModel.rollout``, what ``lfd.CartesianDMP`` calls for the orientation);
- the whole pose: ``CartesianDMP.imitate`` + ``open_loop`` against ``lfd.CartesianDMP``'s
  ``fit`` + ``rollout``.
"""

from __future__ import annotations

import numpy as np

import lfd
from compare import median_time
from lfd import _core

DT = 0.01


def _pose(n):
    import pytransform3d.rotations as pr

    t = np.linspace(0.0, (n - 1) * 0.01, n)
    x = t / t[-1]
    b = x * x * (3 - 2 * x)
    pos = np.column_stack([0.3 * b + 0.05 * np.sin(np.pi * x) ** 2, -0.2 * b, 0.1 * x * x])
    q0 = np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])
    rv = np.column_stack([1.1 * b, 0.5 * np.sin(np.pi * x) ** 2, -0.7 * b + 0.2 * x * x])
    q = np.array([pr.concatenate_quaternions(pr.quaternion_from_compact_axis_angle(r), q0) for r in rv])
    return t, pos, q


def run(quick: bool) -> list[dict]:
    try:
        from movement_primitives.dmp import CartesianDMP
        from movement_primitives.dmp._cartesian_dmp import (
            dmp_open_loop_quaternion,
            dmp_quaternion_imitation,
        )
    except ImportError:  # pragma: no cover - the bench extra installs it
        return []
    rows = []
    rep = 3 if quick else 7
    lengths = (101,) if quick else (101, 501)
    dt = DT
    for n in lengths:
        t, pos, q = _pose(n)
        for nb in (10, 50):
            case = f"T={n} n_basis={nb}"
            cm = lfd.CartesianDMP.movement_primitives_compatible(nb)
            params = lfd.DMP.movement_primitives_compatible(nb)._core_params()

            def lfd_rot(params=params, q=q):
                m = _core.qdmp_fit(q, DT, params)
                return m.rollout(None, None, None, None, 10)[0]

            mp = CartesianDMP(execution_time=t[-1], dt=dt, n_weights_per_dim=nb)
            ft = mp.forcing_term_rot
            a, b = mp.alpha_y[3:], mp.beta_y[3:]

            def mp_rot(q=q, t=t, nb=nb, ft=ft, a=a, b=b):
                w = dmp_quaternion_imitation(t, q, nb, 0.0, a, b, ft.overlap, ft.alpha_z, False)[0]
                ft.weights_[:, :] = w
                return dmp_open_loop_quaternion(t[-1], 0.0, DT, q[0], q[-1], a, b, ft)[1]

            err = np.abs(lfd_rot() - mp_rot()[:n]).max()
            rows.append(dict(task="quaternion dmp fit+rollout", case=case,
                             lfd_s=median_time(lfd_rot, repeat=rep, number=5), peer="movement_primitives",
                             peer_s=median_time(mp_rot, repeat=rep),
                             note=f"rotation part, same config; max |q_lfd - q_mp| = {err:.1e}"))  # fmt: skip

            def lfd_pose(cm=cm, pos=pos, q=q):
                return cm.fit(pos, q, DT).rollout()

            def mp_pose(mp=mp, pos=pos, q=q, t=t):
                mp.imitate(t, np.hstack([pos, q]))
                return mp.open_loop()[1]

            y, qo = lfd_pose()
            err = np.abs(np.hstack([y, qo]) - mp_pose()[:n]).max()
            rows.append(dict(task="cartesian dmp fit+rollout", case=case,
                             lfd_s=median_time(lfd_pose, repeat=rep, number=5), peer="movement_primitives",
                             peer_s=median_time(mp_pose, repeat=rep),
                             note=f"position + orientation; max |pose diff| = {err:.1e}"))  # fmt: skip
    return rows
