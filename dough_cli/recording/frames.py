"""Depth frames on disk: one compressed .npz of plain arrays per frame, no pickle, written
atomically and read back as data from outside (every size, shape and dtype checked before the
data is decompressed; see `load_frame`)."""

from __future__ import annotations

import dataclasses
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..errors import DataError
from ..runs import atomic_file
from ..types import CameraIntrinsics, DepthFrame
from ..units import short_repr, short_text
from .schema import FRAME_FORMAT, FRAMES_DIR, MAX_FRAME_SIDE_PX


def frame_path(directory: Path | str, episode: int, step: int) -> Path:
    return Path(directory) / FRAMES_DIR / f"e{episode:03d}_s{step:03d}.npz"


def crop_frame(frame: DepthFrame, u0: int, v0: int, u1: int, v1: int) -> DepthFrame:
    """Pixels [v0:v1, u0:u1] of `frame` as a frame of their own: the principal point moves by
    (-u0, -v0), so every pixel still deprojects to the same ray. Bounds are clipped to the image."""
    k = frame.intrinsics
    u0, v0 = max(0, int(u0)), max(0, int(v0))
    u1, v1 = min(k.width, int(u1)), min(k.height, int(v1))
    if u1 <= u0 or v1 <= v0:
        raise ValueError(f"empty crop [{u0}:{u1}] x [{v0}:{v1}] of a {k.width}x{k.height} frame")
    cropped = dataclasses.replace(k, width=u1 - u0, height=v1 - v0, cx=k.cx - u0, cy=k.cy - v0)
    depth = np.ascontiguousarray(frame.depth[v0:v1, u0:u1])
    return dataclasses.replace(frame, depth=depth, intrinsics=cropped)


def save_frame(path: Path | str, frame: DepthFrame) -> Path:
    """Write `frame` as a compressed .npz of plain arrays (no pickle), atomically."""
    path = Path(path)
    k = frame.intrinsics
    table = {} if frame.table is None else {"table": np.asarray(frame.table, dtype=np.float64)}
    with atomic_file(path, binary=True) as f:
        np.savez_compressed(
            f,
            format=np.array(FRAME_FORMAT),
            depth=np.asarray(frame.depth, dtype=np.uint16),
            depth_scale=np.float64(frame.depth_scale),
            intrinsics=np.array([k.width, k.height, k.fx, k.fy, k.cx, k.cy], dtype=np.float64),
            world_from_camera=np.asarray(frame.world_from_camera, dtype=np.float64),
            timestamp=np.float64(frame.timestamp),
            **table,
        )
    return path


# Arrays a frame holds: name -> (allowed dtype kinds, shape; None for the depth image's own).
_ARRAYS: dict[str, tuple[str, tuple[int, ...] | None]] = {
    "format": ("U", ()),
    "depth": ("u", None),
    "depth_scale": ("fiu", ()),
    "intrinsics": ("fiu", (6,)),
    "world_from_camera": ("fiu", (4, 4)),
    "timestamp": ("fiu", ()),
    "table": ("f", (6,)),
}
_OPTIONAL = {"table"}  # a frame saved without the plane it was read with (straight from a camera)
_SMALL_ARRAY_BYTES = 4096  # every array but the depth image holds at most 16 numbers
_MAX_DEPTH_BYTES = MAX_FRAME_SIDE_PX * MAX_FRAME_SIDE_PX * 2
# On disk: the depth image compressed (zlib never grows data by more than a few parts in a
# thousand) plus the small arrays and the zip directory.
MAX_FRAME_FILE_BYTES = _MAX_DEPTH_BYTES + (1 << 20)
_MAX_MEMBERS = 64


class _Damaged(Exception):
    """What is wrong with a frame file, in words (load_frame names the file)."""


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, name: str) -> np.ndarray:
    """One .npy member, checked before its data is decompressed: the header's dtype (plain numbers
    of the kinds allowed, never objects: no pickle), shape and size; then exactly that many bytes."""
    kinds, shape = _ARRAYS[name]
    limit = (_MAX_DEPTH_BYTES if name == "depth" else _SMALL_ARRAY_BYTES) + 1024  # + the .npy header
    if info.file_size > limit:
        raise _Damaged(f"array {name!r} would decompress to {info.file_size} bytes, more than {limit}")
    with zf.open(info) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            header = np.lib.format.read_array_header_1_0(f, max_header_size=1024)
        elif version in ((2, 0), (3, 0)):
            header = np.lib.format.read_array_header_2_0(f, max_header_size=1024)
        else:
            raise _Damaged(f"array {name!r}: .npy format version {version} is not supported")
        got_shape, fortran, dtype = header
        if dtype.kind not in kinds:  # objects are of kind O, records and sub-arrays of kind V: none allowed
            raise _Damaged(f"array {name!r} has dtype {short_text(str(dtype), 40)}, expected plain numbers")
        if shape is not None and tuple(got_shape) != shape:
            raise _Damaged(f"array {name!r} has shape {short_repr(got_shape)}, expected {shape}")
        if name == "depth":
            if len(got_shape) != 2:
                raise _Damaged(f"the depth image has shape {short_repr(got_shape)}, expected 2-D")
            if any(not 0 < n <= MAX_FRAME_SIDE_PX for n in got_shape):
                raise _Damaged(
                    f"the depth image is {got_shape[1]} x {got_shape[0]} pixels; each side must be 1 to "
                    f"{MAX_FRAME_SIDE_PX}"
                )
        count = int(np.prod(got_shape, dtype=np.int64))
        size = count * dtype.itemsize
        if size > limit:
            raise _Damaged(f"array {name!r} would hold {size} bytes, more than {limit}")
        data = f.read(size)
        if len(data) != size:
            raise _Damaged(f"array {name!r} is cut off ({len(data)} of {size} bytes)")
        if f.read(1):
            raise _Damaged(f"array {name!r} holds more bytes than its header says")
    array = np.frombuffer(bytearray(data), dtype=dtype, count=count)
    return array.reshape(got_shape, order="F" if fortran else "C")


def _read_arrays(path: Path) -> dict[str, np.ndarray]:
    size = path.stat().st_size
    if size == 0:
        raise _Damaged("the file is empty")
    if size > MAX_FRAME_FILE_BYTES:
        raise _Damaged(f"{size} bytes, more than a frame of at most {MAX_FRAME_SIDE_PX} px a side can be")
    with zipfile.ZipFile(path) as zf:
        infos = zf.infolist()
        if len(infos) > _MAX_MEMBERS:
            raise _Damaged(f"{len(infos)} members; a frame has {len(_ARRAYS)}")
        members = {info.filename: info for info in infos}
        missing = sorted(n for n in _ARRAYS if f"{n}.npy" not in members and n not in _OPTIONAL)
        if missing:
            raise _Damaged(f"missing arrays {missing}; not a {FRAME_FORMAT} file")
        return {name: _read_member(zf, members[f"{name}.npy"], name) for name in _ARRAYS
                if f"{name}.npy" in members}  # fmt: skip


def load_frame(path: Path | str) -> DepthFrame:
    """Read a frame written by `save_frame`; DataError if it is not one.

    A frame file is data from outside, so nothing is trusted before it is checked: the file's size,
    the zip directory, each array's header (dtype: plain numbers, never pickled objects; shape;
    no side of the depth image over MAX_FRAME_SIDE_PX) before its data is decompressed, and then
    the values (finite, positive scale and focal lengths, intrinsics matching the image). A
    truncated, bit-flipped or empty file is a DataError naming it."""
    path = Path(path)
    try:
        arrays = _read_arrays(path)
    except FileNotFoundError:
        raise DataError(f"{path}: frame not found") from None
    except _Damaged as exc:
        raise DataError(f"{path}: not a usable {FRAME_FORMAT} frame: {exc}") from None
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile, zlib.error, NotImplementedError,
            RuntimeError, struct.error, OverflowError) as exc:  # fmt: skip
        reason = short_text(str(exc) or type(exc).__name__)
        raise DataError(f"{path}: not a readable .npz frame (damaged: {reason})") from None
    depth, intr, pose = arrays["depth"], arrays["intrinsics"], arrays["world_from_camera"]
    fmt = arrays["format"]
    if str(fmt) != FRAME_FORMAT or depth.dtype != np.uint16:
        raise DataError(f"{path}: expected a {FRAME_FORMAT} file with a 2-D uint16 depth image")
    numbers = np.concatenate([intr.ravel(), pose.ravel(), arrays["depth_scale"].ravel(),
                              arrays["timestamp"].ravel()]).astype(np.float64)  # fmt: skip
    if not np.isfinite(numbers).all():
        raise DataError(f"{path}: intrinsics, pose, depth_scale or timestamp hold a non-finite number")
    if (int(intr[1]), int(intr[0])) != depth.shape or intr[0] != int(intr[0]) or intr[1] != int(intr[1]):
        raise DataError(f"{path}: intrinsics {intr.shape} or pose {pose.shape} do not match the depth image")
    if float(arrays["depth_scale"]) <= 0 or intr[2] <= 0 or intr[3] <= 0:
        raise DataError(f"{path}: depth_scale and the focal lengths fx, fy must be positive")
    table = arrays.get("table")
    if table is not None and not (
        np.isfinite(table).all() and abs(float(np.linalg.norm(table[:3])) - 1.0) < 1e-6 and table[4] > 0
        and 0 < table[5] <= 1
    ):  # fmt: skip
        raise DataError(f"{path}: its table plane is not a unit normal, offset, positive noise and a share")
    return DepthFrame(
        depth=depth,
        depth_scale=float(arrays["depth_scale"]),
        intrinsics=CameraIntrinsics(int(intr[0]), int(intr[1]), *(float(v) for v in intr[2:])),
        world_from_camera=pose,
        timestamp=float(arrays["timestamp"]),
        table=table,
    )
