"""Demonstration files: NPZ and CSV round trips and clear errors for bad files."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from takeapart.errors import UserError
from takeapart.learning.demos import (
    DemoFormatError,
    Demonstration,
    load_csv,
    load_demonstrations,
    load_npz,
    save_csv,
    save_demonstrations,
    save_npz,
)
from takeapart.learning.synthetic import synthetic_demos


@pytest.fixture
def demos() -> list[Demonstration]:
    rng = np.random.default_rng(4)
    return (synthetic_demos(2, rng, robot="ur10e_1", stage="pick", n_samples=15)
            + synthetic_demos(1, rng, robot="ur10e_2", stage="place", n_samples=10))


def assert_same(a: list[Demonstration], b: list[Demonstration], atol: float = 0.0) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert (x.robot, x.stage, x.name) == (y.robot, y.stage, y.name)
        np.testing.assert_array_equal(x.t, y.t)
        np.testing.assert_allclose(x.T_base_ee, y.T_base_ee, rtol=0, atol=atol)
        np.testing.assert_allclose(x.frames, y.frames, rtol=0, atol=atol)


def test_npz_round_trip_is_exact(tmp_path: Path, demos) -> None:
    path = save_demonstrations(tmp_path / "d.npz", demos)
    assert_same(load_demonstrations(path), demos)


def test_csv_round_trip(tmp_path: Path, demos) -> None:
    path = save_demonstrations(tmp_path / "d.csv", demos)
    back = load_demonstrations(path)
    assert_same(back, demos, atol=1e-12)
    for x, y in zip(back, demos, strict=True):
        np.testing.assert_array_equal(x.positions, y.positions)  # positions written exactly
    text = path.read_text()
    assert text.startswith("# takeapart-demonstrations,1\n# demo,robot,stage,frame,")
    assert "\ndemo,t,x,y,z,qx,qy,qz,qw\n" in text


def test_demonstration_properties(demos) -> None:
    d = demos[0]
    assert d.positions.shape == (15, 3)
    q = d.quaternions
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0)
    assert d.phase[0] == 0.0 and d.phase[-1] == 1.0
    e = Demonstration.from_positions(d.robot, d.stage, d.t, d.positions, *d.frames,
                                     quaternions=q, name="copy")
    np.testing.assert_allclose(e.T_base_ee, d.T_base_ee, atol=1e-12)


CSV_OK = """# takeapart-demonstrations,1
# demo,robot,stage,frame,x,y,z,qx,qy,qz,qw
# a,r1,pick,start,0,0,0,0,0,0,1
# a,r1,pick,goal,1,0,0,0,0,0,1
# a,r1,pick,obstacle,0.5,0,0.2,0,0,0,1
demo,t,x,y,z,qx,qy,qz,qw
a,0.0,0,0,0,0,0,0,1
a,0.5,0.5,0,0.1,0,0,0,1
a,1.0,1,0,0,0,0,0,1
"""


def test_handwritten_csv_reads(tmp_path: Path) -> None:
    p = tmp_path / "ok.csv"
    p.write_text(CSV_OK)
    (d,) = load_csv(p)
    assert (d.robot, d.stage, d.name, d.n_samples) == ("r1", "pick", "a", 3)
    np.testing.assert_allclose(d.T_base_goal[:3, 3], [1, 0, 0])


@pytest.mark.parametrize(
    ("edit", "where", "what"),
    [
        (lambda s: s.replace("takeapart-demonstrations,1", "something-else,1"), ":1",
         "format line"),
        (lambda s: s.replace("takeapart-demonstrations,1", "takeapart-demonstrations,9"),
         ":1", "version"),
        (lambda s: s.replace("a,0.5,0.5,", "a,1.5,0.5,"), ":9", "strictly increasing"),
        (lambda s: s.replace("a,0.5,0.5,0,0.1,0,0,0,1", "a,0.5,0.5,0,0.1,0,0,0,2"), ":8",
         "unit quaternion"),
        (lambda s: s.replace("a,0.5,0.5,", "a,0.5,abc,"), ":8", "'abc' is not a number"),
        (lambda s: s.replace("# a,r1,pick,obstacle,0.5,0,0.2,0,0,0,1\n", ""), "",
         "lacks ['obstacle']"),
        (lambda s: s.replace("pick,obstacle", "pick,wall"), ":5", "'wall' is not one of"),
        (lambda s: s.replace("r1,pick", "r1,grasp"), ":3", "stage: 'grasp' is not one of"),
        (lambda s: s.replace("demo,t,x", "demo,time,x"), ":6", "missing column(s) ['t']"),
        (lambda s: s + "b,0.0,0,0,0,0,0,0,1\n", ":10", "no frames"),
        (lambda s: s.replace("# demo,robot,stage,frame,x,y,z,qx,qy,qz,qw\n", ""), "",
         "frame"),
        (lambda s: s.split("demo,t")[0], "", "sample table"),
        (lambda s: s.replace("a,0.5,0.5,0,0.1,0,0,0,1\na,1.0,1,0,0,0,0,0,1\n", ""), "",
         "N >= 2"),
    ],
)
def test_bad_csv_files_name_the_file_and_the_problem(tmp_path: Path, edit, where, what):
    p = tmp_path / "bad.csv"
    p.write_text(edit(CSV_OK))
    with pytest.raises(DemoFormatError) as exc:
        load_csv(p)
    msg = str(exc.value)
    assert str(p) + where in msg
    assert what in msg
    assert isinstance(exc.value, UserError)


def _npz_bytes(demos, **override) -> bytes:
    """The documented NPZ layout built by hand (so the test checks the docs, not only the
    writer), with some arrays replaced (or dropped: None)."""
    offsets = np.concatenate([[0], np.cumsum([d.n_samples for d in demos])])
    arrays = {
        "format": np.array("takeapart.demonstrations"),
        "version": np.array(1),
        "names": np.array([d.name for d in demos]),
        "robots": np.array([d.robot for d in demos]),
        "stages": np.array([d.stage for d in demos]),
        "offsets": offsets,
        "t": np.concatenate([d.t for d in demos]),
        "T_base_ee": np.concatenate([d.T_base_ee for d in demos]),
        "T_base_start": np.stack([d.T_base_start for d in demos]),
        "T_base_goal": np.stack([d.T_base_goal for d in demos]),
        "T_base_obstacle": np.stack([d.T_base_obstacle for d in demos]),
    }
    for k, v in override.items():
        if v is None:
            arrays.pop(k)
        else:
            arrays[k] = v
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def test_npz_writer_matches_the_documented_layout(tmp_path: Path, demos) -> None:
    a = tmp_path / "a.npz"
    save_npz(a, demos)
    b = tmp_path / "b.npz"
    b.write_bytes(_npz_bytes(demos))
    assert_same(load_npz(a), load_npz(b))


@pytest.mark.parametrize(
    ("override", "field", "what"),
    [
        ({"format": np.array("other")}, "format", "takeapart.demonstrations"),
        ({"version": np.array(2)}, "version", "format version 2"),
        ({"t": None}, "t", "missing"),
        ({"T_base_goal": np.zeros((2, 4, 4))}, "T_base_goal", "expected shape (3, 4, 4)"),
        ({"offsets": np.array([0, 5, 3, 25])}, "offsets", "non-decreasing"),
        ({"stages": np.array(["pick", "pick", "grasp"])}, "stage", "'grasp'"),
    ],
)
def test_bad_npz_files(tmp_path: Path, demos, override, field, what) -> None:
    p = tmp_path / "bad.npz"
    p.write_bytes(_npz_bytes(demos, **override))
    with pytest.raises(DemoFormatError) as exc:
        load_npz(p)
    assert str(p) in str(exc.value) and field in str(exc.value) and what in str(exc.value)


def test_truncated_npz_and_unknown_files(tmp_path: Path, demos) -> None:
    good = save_npz(tmp_path / "good.npz", demos)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[:200])
    with pytest.raises(DemoFormatError, match="truncated or corrupt"):
        load_npz(cut)
    with pytest.raises(DemoFormatError, match="does not exist"):
        load_demonstrations(tmp_path / "missing.npz")
    with pytest.raises(DemoFormatError, match="expected .npz or .csv"):
        load_demonstrations(tmp_path / "d.bag")


def test_bad_poses_are_refused(demos) -> None:
    d = demos[0]
    T = d.T_base_ee.copy()
    T[3, :3, :3] *= 1.1  # not a rotation
    with pytest.raises(DemoFormatError, match=r"T_base_ee.*not orthonormal \(sample 3\)"):
        Demonstration(d.robot, d.stage, d.t, T, *d.frames, name="x")
    F = d.T_base_start.copy()
    F[:3, :3] = np.diag([1.0, 1.0, -1.0])
    with pytest.raises(DemoFormatError, match="reflection"):
        Demonstration(d.robot, d.stage, d.t, d.T_base_ee, F, d.T_base_goal, d.T_base_obstacle)
    with pytest.raises(DemoFormatError, match="robot"):
        Demonstration("bad name", d.stage, d.t, d.T_base_ee, *d.frames)


def test_csv_writer_refuses_duplicate_names(tmp_path: Path, demos) -> None:
    with pytest.raises(UserError, match="unique"):
        save_csv(tmp_path / "d.csv", [demos[0], demos[0]])


def _with_q(demos: list[Demonstration], seed: int = 9) -> list[Demonstration]:
    from dataclasses import replace

    rng = np.random.default_rng(seed)
    return [replace(d, q=rng.uniform(-np.pi, np.pi, (d.n_samples, 6))) for d in demos]


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_joint_configurations_round_trip_exactly(tmp_path: Path, demos, suffix) -> None:
    withq = _with_q(demos)
    back = load_demonstrations(save_demonstrations(tmp_path / f"d{suffix}", withq))
    for x, y in zip(back, withq, strict=True):
        np.testing.assert_array_equal(x.q, y.q)  # repr floats: exact in CSV too
    plain = load_demonstrations(save_demonstrations(tmp_path / f"p{suffix}", demos))
    assert all(d.q is None for d in plain)
    if suffix == ".csv":
        assert "\ndemo,t,x,y,z,qx,qy,qz,qw,q1,q2,q3,q4,q5,q6\n" in (tmp_path / "d.csv").read_text()


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_a_file_holds_joint_configurations_for_all_or_none(tmp_path: Path, demos, suffix):
    mixed = _with_q(demos)[:1] + demos[1:]
    with pytest.raises(UserError, match=r"2 of 3 demonstrations carry no joint configurations"):
        save_demonstrations(tmp_path / f"m{suffix}", mixed)
    assert not (tmp_path / f"m{suffix}").exists()


def test_bad_joint_configurations_are_refused(tmp_path: Path, demos) -> None:
    d = demos[0]
    from dataclasses import replace

    with pytest.raises(DemoFormatError, match=r"q: expected shape \(15, 6\), got \(15, 5\)"):
        replace(d, q=np.zeros((15, 5)))
    with pytest.raises(DemoFormatError, match="q: contains NaN"):
        replace(d, q=np.full((15, 6), np.nan))
    path = save_csv(tmp_path / "d.csv", _with_q(demos))
    text = path.read_text().replace(",q4,q5,q6\n", ",q4,q5,x6\n", 1)
    (tmp_path / "bad.csv").write_text(text)
    with pytest.raises(DemoFormatError, match=r"bad\.csv:\d+: sample header: joint columns "
                       r"q1,q2,q3,q4,q5: expected all of q1,q2,q3,q4,q5,q6 or none"):
        load_csv(tmp_path / "bad.csv")
    lines = text.replace(",q4,q5,x6\n", ",q4,q5,q6\n", 1).splitlines()
    lines[-1] = lines[-1].rsplit(",", 1)[0] + ",oops"  # the last sample's q6
    (tmp_path / "bad2.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(DemoFormatError, match=r"column 'q6'.*'oops' is not a number"):
        load_csv(tmp_path / "bad2.csv")
    buf = io.BytesIO(save_npz(tmp_path / "q.npz", _with_q(demos)).read_bytes())
    with np.load(buf) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["q"] = arrays["q"][:, :4]
    np.savez(tmp_path / "badq.npz", **arrays)
    with pytest.raises(DemoFormatError, match=r"badq\.npz: q: expected \(40, 6\) floats"):
        load_npz(tmp_path / "badq.npz")
