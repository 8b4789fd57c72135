import itertools
import struct

import numpy as np
import pytest

from conftest import require_data
from host.errors import DzsimError
from host.geometry.plot3d import load_plot3d, read_q, read_xyz


def write_plot3d(path, blocks, kind, endian=">", markers=False, multi=False, real=4, iblank=False, pad=b""):
    """Write blocks [(dims, values (N, 3|5), iblank-or-header)] in the given layout, independently of the reader."""
    out = bytearray()

    def record(payload: bytes):
        mark = struct.pack(endian + "i", len(payload)) if markers else b""
        out.extend(mark + payload + mark)

    ints = np.dtype(endian + "i4")
    reals = np.dtype(f"{endian}f{real}")
    if multi:
        record(np.array([len(blocks)], ints).tobytes())
    record(np.array([d for dims, _, _ in blocks for d in dims], ints).tobytes())
    for dims, values, extra in blocks:
        if kind == "xyz":
            payload = values.T.astype(reals).tobytes()
            if iblank:
                payload += extra.astype(ints).tobytes()
            record(payload)
        else:
            record(np.array(extra, reals).tobytes())
            record(values.T.astype(reals).tobytes())
    path.write_bytes(bytes(out) + pad)
    return path


def make_blocks(dims_list, columns, seed=0):
    """Random float32-exact arrays for each block, with an iblank pattern."""
    rng = np.random.default_rng(seed)
    blocks = []
    for dims in dims_list:
        n = int(np.prod(dims))
        values = rng.normal(size=(n, columns)).astype(np.float32).astype(np.float64)
        blanks = rng.integers(-1, 2, n).astype(np.int32)
        blocks.append((dims, values, blanks))
    return blocks


LAYOUTS = list(itertools.product((">", "<"), (False, True), (False, True), (4, 8)))


@pytest.mark.parametrize("endian,markers,multi,real", LAYOUTS)
@pytest.mark.parametrize("iblank", (False, True))
def test_xyz_layouts_round_trip(tmp_path, endian, markers, multi, real, iblank):
    dims_list = [(3, 4, 5), (2, 3, 2)] if multi else [(4, 3, 2)]
    blocks = make_blocks(dims_list, 3)
    path = write_plot3d(tmp_path / "g.xyz", blocks, "xyz", endian, markers, multi, real, iblank)
    got = read_xyz(path)
    assert len(got) == len(blocks)
    for (dims, xyz, blanks), (gdims, gxyz, gblanks) in zip(blocks, got):
        assert gdims == dims
        assert gxyz.dtype == np.float64 and gxyz.shape == (int(np.prod(dims)), 3)
        np.testing.assert_array_equal(gxyz, xyz)
        if iblank:
            assert gblanks.dtype == np.int32
            np.testing.assert_array_equal(gblanks, blanks)
        else:
            assert gblanks is None


@pytest.mark.parametrize("endian,markers,multi,real", LAYOUTS)
def test_q_layouts_round_trip(tmp_path, endian, markers, multi, real):
    dims_list = [(3, 4, 5), (2, 3, 2)] if multi else [(4, 3, 2)]
    headers = [(2.5, 0.5, 1.0e6, 3.25), (0.75, -1.0, 10.0, 0.0)]
    blocks = [(d, q, h) for (d, q, _), h in zip(make_blocks(dims_list, 5), headers)]
    path = write_plot3d(tmp_path / "s.q", blocks, "q", endian, markers, multi, real)
    got = read_q(path)
    for (dims, q, header), (gdims, gq, gheader) in zip(blocks, got):
        assert gdims == dims and gheader == header
        np.testing.assert_array_equal(gq, q)


def test_load_plot3d_attaches_q(tmp_path):
    grid_blocks = make_blocks([(3, 4, 5), (2, 3, 2)], 3)
    sol_blocks = [(d, q, (1.0, 2.0, 3.0, 4.0)) for d, q, _ in make_blocks([(3, 4, 5), (2, 3, 2)], 5, seed=1)]
    xyz = write_plot3d(tmp_path / "g.xyz", grid_blocks, "xyz", "<", True, True, 8, True)
    q = write_plot3d(tmp_path / "g.q", sol_blocks, "q", ">", False, True, 4)
    grid = load_plot3d(xyz, q)
    assert [b.dims for b in grid.blocks] == [(3, 4, 5), (2, 3, 2)]
    np.testing.assert_array_equal(grid.blocks[1].q, sol_blocks[1][1])
    np.testing.assert_array_equal(grid.blocks[0].iblank, grid_blocks[0][2])
    assert grid.blocks[0].q_header == (1.0, 2.0, 3.0, 4.0)
    assert load_plot3d(xyz).blocks[0].q is None


def test_q_trailing_zeros_accepted_but_not_other_bytes(tmp_path):
    blocks = [(d, q, (1.0, 0.0, 1.0, 0.0)) for d, q, _ in make_blocks([(4, 3, 2)], 5)]
    padded = write_plot3d(tmp_path / "pad.q", blocks, "q", pad=bytes(484))
    np.testing.assert_array_equal(read_q(padded)[0][1], blocks[0][1])
    junk = write_plot3d(tmp_path / "junk.q", blocks, "q", pad=bytes(10) + b"\x01")
    with pytest.raises(DzsimError, match="junk.q"):
        read_q(junk)


def test_xyz_one_byte_too_many(tmp_path):
    path = write_plot3d(tmp_path / "extra.xyz", make_blocks([(4, 3, 2)], 3), "xyz", pad=b"\x00")
    with pytest.raises(DzsimError, match=r"extra\.xyz: file is 301 bytes, expected 300 for a whole 4 x 3 x 2"):
        read_xyz(path)


@pytest.mark.parametrize("kind,cut", [("xyz", 1), ("xyz", 100), ("q", 1), ("q", 9)])
def test_truncated(tmp_path, kind, cut):
    blocks = make_blocks([(4, 3, 2)], 3 if kind == "xyz" else 5)
    if kind == "q":
        blocks = [(d, v, (0.0,) * 4) for d, v, _ in blocks]
    path = write_plot3d(tmp_path / f"cut.{kind}", blocks, kind)
    path.write_bytes(path.read_bytes()[:-cut])
    with pytest.raises(DzsimError, match=rf"cut\.{kind}: file is \d+ bytes") as e:
        (read_xyz if kind == "xyz" else read_q)(path)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("content", [b"", b"abc", b"\xff" * 64])
def test_garbage(tmp_path, content):
    path = tmp_path / "bad.bin"
    path.write_bytes(content)
    with pytest.raises(DzsimError, match=r"bad\.bin: file is \d+ bytes"):
        read_xyz(path)


def test_missing_file(tmp_path):
    with pytest.raises(DzsimError, match="nowhere.xyz: no such file"):
        read_xyz(tmp_path / "nowhere.xyz")


def test_nan_coordinate_names_block_and_node(tmp_path):
    blocks = make_blocks([(3, 4, 5), (2, 3, 2)], 3)
    blocks[1][1][1 + 2 * (1 + 3 * 1)] = [0.0, np.nan, 0.0]
    path = write_plot3d(tmp_path / "nan.xyz", blocks, "xyz", multi=True)
    with pytest.raises(DzsimError, match=r"nan\.xyz: block 2 of 2 .*\(i, j, k\) = \(1, 1, 1\)"):
        read_xyz(path)


def test_inf_coordinate_in_whole_file(tmp_path):
    blocks = make_blocks([(4, 3, 2)], 3)
    blocks[0][1][5, 2] = np.inf
    path = write_plot3d(tmp_path / "inf.xyz", blocks, "xyz")
    with pytest.raises(DzsimError, match=r"inf\.xyz: grid .*\(1, 1, 0\)"):
        read_xyz(path)


@pytest.mark.parametrize("dims", [(0, 4, 4), (4, 1, 4)])
def test_degenerate_dims(tmp_path, dims):
    path = write_plot3d(tmp_path / "flat.xyz", make_blocks([dims], 3), "xyz")
    with pytest.raises(DzsimError, match=rf"flat\.xyz: grid has dims {dims[0]} x {dims[1]} x {dims[2]}"):
        read_xyz(path)


def test_q_dims_must_match_grid(tmp_path):
    xyz = write_plot3d(tmp_path / "g.xyz", make_blocks([(4, 3, 2)], 3), "xyz")
    q = write_plot3d(tmp_path / "g.q", [(d, v, (0.0,) * 4) for d, v, _ in make_blocks([(4, 2, 3)], 5)], "q")
    with pytest.raises(DzsimError, match=r"g\.q: block 1 has dims 4 x 2 x 3, expected 4 x 3 x 2"):
        load_plot3d(xyz, q)
    q2 = write_plot3d(tmp_path / "two.q", [(d, v, (0.0,) * 4) for d, v, _ in
                                          make_blocks([(4, 3, 2), (2, 2, 2)], 5)], "q", multi=True)
    with pytest.raises(DzsimError, match=r"two\.q: has 2 blocks, expected 1"):
        load_plot3d(xyz, q2)


# ---------------------------------------------------------------- the real data sets

def ranges(a):
    return np.round(a.min(axis=0), 3).tolist(), np.round(a.max(axis=0), 3).tolist()


def test_blunt_fin():
    grid = load_plot3d(require_data("bluntfin/bluntfinxyz.bin"), require_data("bluntfin/bluntfinq.bin"))
    (b,) = grid.blocks
    assert b.dims == (40, 32, 32) and b.iblank is None
    lo, hi = ranges(b.xyz)
    assert lo == [-7.816, 0.0, 0.0] and hi == [14.362, 8.328, 5.724]
    lo, hi = ranges(b.q)
    assert lo == [0.193, -2.184, -0.325, -3.734, 0.769] and hi == [4.977, 5.79, 3.545, 1.503, 25.161]
    assert round(b.q[:, 0].min(), 4) == 0.1926
    assert np.allclose(b.q_header, (2.95, 0.0, 2.1e6, 1.3911), rtol=1e-6)


def test_combustor():
    grid = load_plot3d(require_data("combustor/combxyz.bin"), require_data("combustor/combq.bin"))
    (b,) = grid.blocks
    assert b.dims == (57, 33, 25) and b.iblank is None
    lo, hi = ranges(b.xyz)
    assert lo == [0.0, -5.662, 23.331] and hi == [16.51, 5.662, 36.195]
    assert round(b.q[:, 0].min(), 4) == 0.1978 and round(b.q[:, 0].max(), 4) == 0.7104
    assert not b.q[:, 4].any() and b.q_header == (0.0, 0.0, 0.0, 0.0)


def test_oxygen_post():
    grid = load_plot3d(require_data("oxygen_post/postxyz.bin"), require_data("oxygen_post/postq.bin"))
    (b,) = grid.blocks
    ni, nj, nk = b.dims
    assert b.dims == (38, 76, 38)
    assert (b.iblank == 1).sum() == 105412 and (b.iblank == -1).sum() == 4332
    seam_j = np.unique(np.nonzero(b.iblank.reshape(nk, nj, ni) == -1)[1])
    assert seam_j.tolist() == [0, 74, 75]
    xyz = b.xyz.reshape(nk, nj, ni, 3)
    assert np.array_equal(xyz[:, 0], xyz[:, -1])
    assert (b.q[:, 0] == 1.0).all()
    lo, hi = ranges(b.q[:, 1:])
    assert lo == [-0.215, -0.676, -0.424, -0.542] and hi == [1.362, 0.685, 0.305, 4.396]
    assert b.q_header == (1.0, 1.0, 1000.0, 46.0)
