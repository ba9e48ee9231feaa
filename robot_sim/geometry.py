"""Rigid transforms and primitive meshes for the simulated studio (pure numpy, no pybullet).

Meshes are (vertices Nx3, indices Mx3, uvs Nx2, normals Nx3) tuples in a part's local frame;
``world`` and ``presenter`` hand them to pybullet's ``createVisualShape(GEOM_MESH, …)``.
"""
from __future__ import annotations

import math

import numpy as np

Mesh = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


# --------------------------------------------------------------------------- transforms
def trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    T = np.eye(4)
    T[0, 0], T[0, 2], T[2, 0], T[2, 2] = c, s, -s, c
    return T


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def quat_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    """(qx, qy, qz, qw) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, float)[:3, :3]
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        w, x, y, z = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        w, x, y, z = (R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        w, x, y, z = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        w, x, y, z = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s
    n = math.sqrt(x * x + y * y + z * z + w * w)
    return (x / n, y / n, z / n, w / n)


def matrix_from_quat(q) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def pose7(T: np.ndarray) -> list[float]:
    """x, y, z, qx, qy, qz, qw of a 4x4 transform."""
    return [float(v) for v in T[:3, 3]] + [float(v) for v in quat_from_matrix(T)]


def base_transform(xyz, yaw_deg: float) -> np.ndarray:
    return trans(*xyz) @ rot_z(math.radians(yaw_deg))


# --------------------------------------------------------------------------- meshes
def ellipsoid(rx: float, ry: float, rz: float, n_lat: int = 16, n_lon: int = 24,
              uv_fn=None) -> Mesh:
    """Ellipsoid centred at the origin; ``uv_fn(unit_normal_xyz) -> (u, v)`` maps texture."""
    verts, uvs, norms = [], [], []
    for i in range(n_lat + 1):
        th = math.pi * i / n_lat  # 0 at +z
        for j in range(n_lon + 1):
            ph = 2 * math.pi * j / n_lon
            d = np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])
            verts.append(d * (rx, ry, rz))
            n = d / np.array([rx, ry, rz])
            norms.append(n / np.linalg.norm(n))
            uvs.append(uv_fn(d) if uv_fn else (j / n_lon, i / n_lat))
    idx = []
    w = n_lon + 1
    for i in range(n_lat):
        for j in range(n_lon):
            a, b, c, d_ = i * w + j, i * w + j + 1, (i + 1) * w + j, (i + 1) * w + j + 1
            if i > 0:
                idx.append((a, c, b))
            if i < n_lat - 1:
                idx.append((b, c, d_))
    return (np.array(verts), np.array(idx, dtype=np.int32), np.array(uvs, float), np.array(norms))


def loft(sections: list[tuple[float, float, float]], n_around: int = 24, cap: bool = True) -> Mesh:
    """Closed surface through elliptical cross-sections ``(z, half_width_y, half_depth_x)``.

    Sections go bottom to top; used for the torso, whose shoulder sections give the omega.
    """
    verts, norms, uvs = [], [], []
    for k, (z, hy, hx) in enumerate(sections):
        for j in range(n_around + 1):
            ph = 2 * math.pi * j / n_around
            verts.append((hx * math.cos(ph), hy * math.sin(ph), z))
            n = np.array([math.cos(ph) / max(hx, 1e-6), math.sin(ph) / max(hy, 1e-6), 0.0])
            norms.append(n / np.linalg.norm(n))
            uvs.append((j / n_around, k / max(1, len(sections) - 1)))
    idx = []
    w = n_around + 1
    for k in range(len(sections) - 1):
        for j in range(n_around):
            a, b, c, d = k * w + j, k * w + j + 1, (k + 1) * w + j, (k + 1) * w + j + 1
            idx += [(a, b, c), (b, d, c)]
    if cap:
        for k, sign in ((0, -1.0), (len(sections) - 1, 1.0)):
            centre = len(verts)
            verts.append((0.0, 0.0, sections[k][0]))
            norms.append((0.0, 0.0, sign))
            uvs.append((0.5, 0.5))
            for j in range(n_around):
                a, b = k * w + j, k * w + j + 1
                idx.append((centre, b, a) if sign < 0 else (centre, a, b))
    return (np.array(verts, float), np.array(idx, dtype=np.int32), np.array(uvs, float), np.array(norms, float))


def quad(width: float, height: float) -> Mesh:
    """A textured rectangle in the local x-z plane facing −y (u right, v down in the image)."""
    w, h = width / 2, height / 2
    verts = np.array([(-w, 0, -h), (w, 0, -h), (w, 0, h), (-w, 0, h)], float)
    uvs = np.array([(0, 1), (1, 1), (1, 0), (0, 0)], float)
    norms = np.tile((0.0, -1.0, 0.0), (4, 1))
    idx = np.array([(0, 1, 2), (0, 2, 3)], dtype=np.int32)
    return verts, idx, uvs, norms


def write_obj(mesh: Mesh, path) -> None:
    """Wavefront OBJ with uvs and normals (pybullet's EGL path loads meshes only from files)."""
    v, idx, uv, n = mesh
    lines = [f"v {a:.6f} {b:.6f} {c:.6f}" for a, b, c in v]
    lines += [f"vt {a:.6f} {1.0 - b:.6f}" for a, b in uv]  # OBJ's v axis points up
    lines += [f"vn {a:.6f} {b:.6f} {c:.6f}" for a, b, c in n]
    lines += ["f " + " ".join(f"{k + 1}/{k + 1}/{k + 1}" for k in tri) for tri in idx]
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
