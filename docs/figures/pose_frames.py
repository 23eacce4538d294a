"""The 3-D pose figure of docs/pose.md: ``python docs/figures/pose_frames.py`` writes pose_frames.png.

Three noisy pose demonstrations, their nominal pose (lfd.nominal_pose, Riemannian GMM/GMR on
S^3) and a lfd.CartesianDMP learnt from the nominal, carried to a new goal position and goal
orientation; tool frames (x red, y green, z blue) drawn along each path.
"""

from __future__ import annotations

import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytransform3d.rotations as pr  # noqa: E402

import lfd  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent


def demo(seed, n=120):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n)
    b = t * t * (3 - 2 * t)
    pos = np.column_stack([0.4 * b, 0.15 * np.sin(np.pi * t), 0.2 * b - 0.05 * np.sin(2 * np.pi * t)])
    pos += 0.004 * rng.normal(size=pos.shape).cumsum(axis=0) / np.sqrt(n)
    rv = np.column_stack([1.2 * b, 0.4 * np.sin(np.pi * t), -0.8 * b]) + 0.03 * rng.normal(size=(n, 3))
    q0 = pr.quaternion_from_compact_axis_angle([0.0, 0.3, 0.0])
    q = np.array([pr.concatenate_quaternions(pr.quaternion_from_compact_axis_angle(r), q0) for r in rv])
    return pos, q


def frames(ax, pos, q, every, scale, alpha=1.0):
    for k in range(0, len(pos), every):
        R = pr.matrix_from_quaternion(q[k])
        for j, c in enumerate("rgb"):
            e = pos[k] + scale * R[:, j]
            ax.plot(*zip(pos[k], e), color=c, alpha=alpha, lw=1.2)


def main():
    demos = [demo(s) for s in range(3)]
    x, q, _, r_cov = lfd.nominal_pose(demos, n_components=5, n_steps=120)
    m = lfd.CartesianDMP(n_basis=30).fit(x, q, 1.0 / 119)
    goal_q = pr.concatenate_quaternions(pr.quaternion_from_compact_axis_angle([0.0, 0.0, 1.2]), q[-1])
    y, qo = m.rollout(goal=x[-1] + [0.0, 0.15, -0.1], goal_orientation=goal_q)
    fig = plt.figure(figsize=(11, 5))
    for i, (title, paths) in enumerate(
        [("demonstrations and nominal (GMR on S^3)", [(d[0], d[1], 0.25) for d in demos] + [(x, q, 1.0)]),
         ("CartesianDMP to a new goal pose", [(x, q, 0.25), (y, qo, 1.0)])]
    ):  # fmt: skip
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        for p, qq, a in paths:
            ax.plot(*p.T, color="k", alpha=a, lw=1)
            frames(ax, p, qq, 12, 0.04, alpha=a)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.set_box_aspect((1, 1, 1))
    fig.tight_layout()
    fig.savefig(HERE / "pose_frames.png", dpi=110)
    err = 2 * np.arctan2(np.linalg.norm(pr.concatenate_quaternions(qo[-1], pr.q_conj(goal_q))[1:]),
                         abs(pr.concatenate_quaternions(qo[-1], pr.q_conj(goal_q))[0]))  # fmt: skip
    print(f"goal orientation error {err:.1e} rad; max tangent std of the nominal "
          f"{np.sqrt(np.linalg.eigvalsh(r_cov).max()):.3f} rad")  # fmt: skip


if __name__ == "__main__":
    main()
