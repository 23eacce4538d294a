"""The real-data yardstick (benches/real_data.py, docs/real-data.md): its data and its protocol.

- the dVRK trials kept in tests/data/dvrk-needle/ load with the documented keys and shapes (40 trials,
  T 142-220, unit sign-continuous quaternions);
- the bench's leave-one-out error of ``lfd.DMP()`` on the mean of LASA GShape equals a plain numpy
  recomputation of the protocol (resampling to 200 samples, folds, extent, rms at equal normalised time);
- movement_primitives' DMP on that shape is within ``MP_FACTOR`` of it (measured: 7.49 % against 7.47 %);
- the quaternion helpers (resampling, angles, the mean) against closed forms, and the command line on one
  shape.
"""

from __future__ import annotations

import json
import pathlib
import sys

import numpy as np
import pytest

import lfd
from conftest import lasa_demos

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benches"))
import _real_data as rd  # noqa: E402
import real_data  # noqa: E402

DVRK = pathlib.Path(__file__).resolve().parent / "data" / "dvrk-needle" / "trials-01-40.npz"
SHAPE = "GShape"
#: movement_primitives' DMP error on SHAPE within this factor of lfd.DMP()'s, either way.
MP_FACTOR = 1.25


def test_dvrk_file_keys_and_shapes():
    assert rd.DVRK_FILE == DVRK
    with np.load(DVRK) as d:
        keys = set(d.files)
        expected = {f"{a}_{w}_{k}" for a in ("arm1", "arm2") for w in ("pos", "quat") for k in range(1, 41)}
        assert keys == expected | {f"target_{k}" for k in range(1, 41)}
        for k in range(1, 41):
            n = len(d[f"arm1_pos_{k}"])
            assert 142 <= n <= 220, (k, n)
            for arm in ("arm1", "arm2"):
                pos, q = d[f"{arm}_pos_{k}"], d[f"{arm}_quat_{k}"]
                assert pos.shape == (n, 3) and q.shape == (n, 4), (k, arm)
                assert np.all(np.isfinite(pos)) and np.abs(pos).max() < 1.0  # metres
                assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9), (k, arm)
                assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0.0), (k, arm)  # sign-continuous
            assert d[f"target_{k}"].shape == (3,)
    assert rd.dvrk_trial_ids(DVRK) == list(range(1, 41))
    ids, pos, quat = rd.dvrk_arm(DVRK, "arm1")
    assert pos.shape == (40, rd.DVRK_SAMPLES, 3) and quat.shape == (40, rd.DVRK_SAMPLES, 4)
    with np.load(DVRK) as d:  # the ends are kept
        assert np.array_equal(pos[0, [0, -1]], d["arm1_pos_1"][[0, -1]])
        assert np.allclose(quat[0, [0, -1]], d["arm1_quat_1"][[0, -1]], atol=1e-12)


def _numpy_protocol(name):
    """Leave one demo out on LASA ``name`` written out in numpy: per fold, the rms distance (in % of
    the 7 demos' largest bounding-box side) between lfd.DMP()'s rollout of the 6 others' mean and the
    held-out demo, all resampled to 200 samples in normalised time."""
    raw = [pos for pos, _, _ in lasa_demos(name)]
    u = np.linspace(0.0, 1.0, 200)
    demos = []
    for pos in raw:
        s = np.linspace(0.0, 1.0, len(pos))
        demos.append(np.column_stack([np.interp(u, s, pos[:, 0]), np.interp(u, s, pos[:, 1])]))
    demos = np.array(demos)
    ext = max(np.max(demos[:, :, j]) - np.min(demos[:, :, j]) for j in range(2))
    errors = []
    for k in range(7):
        mean = np.mean(np.delete(demos, k, axis=0), axis=0)
        y = lfd.DMP().fit(mean, 1.0 / 199).rollout(demos[k][0], demos[k][-1])[0]
        errors.append(100.0 * np.sqrt(np.mean(np.sum((y - demos[k]) ** 2, axis=1))) / ext)
    return errors


def test_lasa_protocol_against_numpy():
    pytest.importorskip("movement_primitives.dmp")
    res = real_data.run_lasa([SHAPE], ["dmp", "mp_dmp"], real_data.Clock(), log=lambda *a: None)
    ours = np.array(res["errors"]["dmp"][SHAPE])
    ref = np.array(_numpy_protocol(SHAPE))
    assert ours.shape == (7,)
    np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=0)
    assert 1.0 < ref.mean() < 20.0  # a few % of the extent (measured 7.47)
    mp = float(np.mean(res["errors"]["mp_dmp"][SHAPE]))
    assert ref.mean() / MP_FACTOR < mp < MP_FACTOR * ref.mean(), (mp, ref.mean())


def test_quaternion_helpers():
    rng = np.random.default_rng(0)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angles = np.linspace(0.0, 1.5, 31)  # a rotation about one axis, uniform in time
    q = np.column_stack([np.cos(angles / 2), np.sin(angles / 2)[:, None] * axis])
    q[5] *= -1  # a sign jump: the same rotation
    r = rd.resample_quat(q, 11)
    want = np.linspace(0.0, 1.5, 11)
    np.testing.assert_allclose(r, np.column_stack([np.cos(want / 2), np.sin(want / 2)[:, None] * axis]),
                               atol=1e-12)  # fmt: skip
    # angle of q_ref^-1 q, whatever the signs
    ref = np.tile(q[0], (len(q), 1))
    np.testing.assert_allclose(rd.quat_angles(ref, q), angles, atol=1e-12)
    np.testing.assert_allclose(rd.quat_angles(ref, -q), angles, atol=1e-12)
    assert rd.rms_angle(q, q) == 0.0
    # the mean of rotations by +a and -a about one axis (one path sign-flipped) is the identity
    a = np.array([0.2, 0.4])
    plus = np.column_stack([np.cos(a / 2), np.sin(a / 2), 0 * a, 0 * a])
    minus = -np.column_stack([np.cos(a / 2), -np.sin(a / 2), 0 * a, 0 * a])
    np.testing.assert_allclose(rd.quat_mean([plus, minus]), [[1, 0, 0, 0], [1, 0, 0, 0]], atol=1e-12)


def test_command_line_one_shape(tmp_path, capsys):
    pytest.importorskip("movement_primitives.dmp")
    out = tmp_path / "r.json"
    assert real_data.main(["--lasa-only", "--shapes", SHAPE, "--methods", "dmp,mp_dmp,mean", "--json",
                           str(out)]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "LASA handwriting: 1 shapes" in text and "wins vs mp" in text
    data = json.loads(out.read_text())
    assert set(data["lasa"]["errors"]) == {"dmp", "mp_dmp", "mean"}
    np.testing.assert_allclose(data["lasa"]["errors"]["dmp"][SHAPE], _numpy_protocol(SHAPE), rtol=1e-12)
    with pytest.raises(SystemExit):
        real_data.main(["--methods", "nope"])
