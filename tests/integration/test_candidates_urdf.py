"""``axbycz candidates --urdf A.urdf,C.urdf`` end to end: URDF arms written from the DH
parameters of the built-in Panda and UR5, so the pool's poses can be checked against the
built-in (independent, vectorised) forward kinematics at the joint angles the pool records."""

import numpy as np
import pytest
from pytransform3d.urdf import UrdfTransformManager

from relax.residuals import predict_B
from studies.cli import main
from studies.pools import urdf_robot
from studies.robots import panda, ur5
from studies.scenarios import EXPERIMENT_TRUTH, in_view
from uncertainty.candidates import load_candidates


def _urdf(robot):
    """URDF text of a DH robot: per joint a revolute joint about z and a fixed link transform.

    Standard DH, T_k = Rz(q) [Tz(d) Tx(a) Rx(alpha)]: the fixed part has xyz (a, 0, d), rpy
    (alpha, 0, 0). Modified DH, T_k = [Tx(a) Rx(alpha)] Rz(q) [Tz(d)]: the revolute joint's
    origin is (a, 0, 0), rpy (alpha, 0, 0), the fixed part (0, 0, d).
    """
    links, joints = ['<link name="base"/>'], []
    parent = "base"
    for k in range(robot.dof):
        a, d, al = robot.a[k], robot.d[k], robot.alpha[k]
        lo, hi = robot.qlim[k]
        pre, post = (f"{a} 0 0", f"0 0 {d}") if robot.modified else ("0 0 0", f"{a} 0 {d}")
        pre_rpy, post_rpy = (f"{al} 0 0", "0 0 0") if robot.modified else ("0 0 0", f"{al} 0 0")
        links += [f'<link name="m{k}"/>', f'<link name="l{k}"/>']
        joints.append(
            f'<joint name="q{k + 1}" type="revolute"><parent link="{parent}"/>'
            f'<child link="m{k}"/><origin xyz="{pre}" rpy="{pre_rpy}"/><axis xyz="0 0 1"/>'
            f'<limit lower="{lo}" upper="{hi}" effort="1" velocity="1"/></joint>'
        )
        joints.append(
            f'<joint name="f{k + 1}" type="fixed"><parent link="m{k}"/><child link="l{k}"/>'
            f'<origin xyz="{post}" rpy="{post_rpy}"/></joint>'
        )
        parent = f"l{k}"
    flange = getattr(robot, "flange", None)
    if flange is not None:
        links.append('<link name="flange"/>')
        joints.append(
            f'<joint name="flange" type="fixed"><parent link="{parent}"/><child link="flange"/>'
            f'<origin xyz="{" ".join(map(str, flange[:3, 3]))}" rpy="0 0 0"/></joint>'
        )
    body = "\n".join(links + joints)
    return f'<?xml version="1.0"?>\n<robot name="{robot.name}">\n{body}\n</robot>\n'


@pytest.fixture(scope="module")
def urdfs(tmp_path_factory):
    d = tmp_path_factory.mktemp("urdf")
    (d / "panda.urdf").write_text(_urdf(panda()))
    (d / "ur5.urdf").write_text(_urdf(ur5()))
    return d


def test_urdf_chain_matches_the_dh_robot(urdfs):
    rng = np.random.default_rng(0)
    for name, robot in (("panda", panda()), ("ur5", ur5())):
        chain = urdf_robot(urdfs / f"{name}.urdf")
        assert chain.dof == robot.dof and chain.base == "base"
        np.testing.assert_allclose(chain.qlim, robot.qlim)
        q = robot.random_configurations(20, rng)
        np.testing.assert_allclose(chain.fkine(q), robot.fkine(q), atol=1e-12)
        tm = UrdfTransformManager()  # pytransform3d's own forward kinematics, one pose at a time
        tm.load_urdf((urdfs / f"{name}.urdf").read_text())
        for row, T in zip(q[:3], chain.fkine(q[:3])):
            for joint, angle in zip(chain.joints, row):
                tm.set_joint(joint, angle)
            np.testing.assert_allclose(T, tm.get_transform(chain.tip, "base"), atol=1e-12)


def test_candidates_from_urdf_end_to_end(urdfs, tmp_path, capsys):
    out = tmp_path / "pool.csv"
    argv = ["candidates", "--urdf", f"{urdfs / 'panda.urdf'},{urdfs / 'ur5.urdf'}"]
    assert main([*argv, "--n", "25", "--seed", "1", "--out", str(out)]) == 0
    pool = load_candidates(out)
    assert len(pool) == 25
    rows = np.array(pool.rows, dtype=float)
    qA = rows[:, [pool.header.index(f"qA{k}") for k in range(1, 8)]]
    qC = rows[:, [pool.header.index(f"qC{k}") for k in range(1, 7)]]
    for q, robot in ((qA, panda()), (qC, ur5())):
        assert np.all(q >= robot.qlim[:, 0]) and np.all(q <= robot.qlim[:, 1])
    np.testing.assert_allclose(pool.A, panda().fkine(qA), atol=1e-9)
    np.testing.assert_allclose(pool.C, ur5().fkine(qC), atol=1e-9)
    assert np.all(in_view(predict_B(pool.A, pool.C, *EXPERIMENT_TRUTH)))
    capsys.readouterr()
    assert main([*argv, "--n", "25", "--out", str(out)]) == 2  # no overwrite without --force
    assert "axbycz: error:" in capsys.readouterr().err


@pytest.mark.parametrize(
    "text, expected",
    [
        ("not xml", "Expected a URDF robot"),
        (
            '<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="fixed">'
            '<parent link="a"/><child link="b"/></joint></robot>',
            "Expected movable joints",
        ),
    ],
)
def test_bad_urdf_is_one_clear_line(tmp_path, capsys, text, expected):
    bad = tmp_path / "bad.urdf"
    bad.write_text(text)
    argv = ["candidates", "--urdf", f"{bad},{bad}", "--out", str(tmp_path / "p.csv")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("axbycz: error:") and expected in err[0]
    assert (
        main(
            [
                "candidates",
                "--urdf",
                f"{tmp_path / 'none.urdf'},{bad}",
                "--out",
                str(tmp_path / "p.csv"),
            ]
        )
        == 2
    )
    assert "Expected a readable URDF file" in capsys.readouterr().err
