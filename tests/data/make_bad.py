"""Generate the hostile-input corpus in tests/data/bad/ (run: python tests/data/make_bad.py).

Every file is small and made here from analytic shapes; `EXPECTED` says what each must give. The 2M-face mesh
is not stored (tens of MB): `huge_mesh(path)` writes it on demand.
"""

from __future__ import annotations

import struct
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
BAD = HERE / "bad"

# file -> (expected exit code, a word the one-line error must contain; for exit 0: a word of the note or "")
EXPECTED = {
    "empty.obj": (2, "empty"),
    "no_faces.obj": (2, "no triangles"),
    "garbage.obj": (2, "no triangles"),
    "garbage.ply": (2, "cannot parse"),
    "garbage.stl": (2, "no triangles|cannot parse|truncated or corrupted"),
    "truncated.ply": (2, "truncated ply file: the header says 162 vertices and 320 faces"),
    "truncated_ascii.ply": (2, "truncated ply file: the header says 320 faces, the file has 300"),
    "truncated.stl": (2, "truncated"),
    "nan.obj": (2, "nan|finite"),
    "inf.obj": (2, "nan|finite|inf"),
    "index_out_of_range.off": (2, "index|range"),
    "negative_index.off": (2, "index|range|negative"),
    "duplicate_faces.obj": (2, "duplicate"),
    "zero_area.obj": (2, "zero-area|degenerate|area"),
    "bowtie.obj": (2, "manifold|components"),
    "nonmanifold_edge.obj": (2, "manifold"),
    "cad_skinny.stl": (0, ""),  # 1000:1 slivers: the hierarchical parametrization handles them
    "open.obj": (2, "boundary"),
    "two_components.obj": (2, "component"),
    "torus.obj": (2, "genus"),
    "quads.obj": (0, ""),
    "unreferenced.obj": (0, ""),
    "inward.obj": (0, "inward"),
    "scale_1e30.ply": (0, ""),
    "scale_1e-30.ply": (0, ""),
    # issue 21: OBJ details that must read exactly as the plain file (icosphere_mesh(2): 162 vertices, 320 faces)
    "bom_crlf.obj": (0, ""),
    "tabs_comments_vn_vt.obj": (0, ""),
    "colours.obj": (0, ""),
    "relative_index.obj": (0, ""),
    "unreferenced_first.obj": (0, ""),
    "index_zero.obj": (2, r"line 168: face index 0 is invalid: obj indices start at 1"),
    "index_out_of_range.obj": (2, r"line 166: face index 173 is out of range: the file has 162 vertices \(1\.\.162\)"),
    "scale_1e200.ply": (2, r"coordinates too large \(largest \|coordinate\| 1\.2e\+200"),
    "scale_1e-200.ply": (2, "coordinates too small"),
    # issue 21, 3-4: shapes the pipeline handles only in part (see DENOISE_EXPECTED, and tests/test_hostile.py for
    # `imd denoise --transfer` and `imd repair --force` on them): a sphere scaled 1000:1:1 (the issue's), 100:1:1,
    # and a 1 x 1 x 0.01 plate
    "anisotropic.obj": (0, ""),
    "anisotropic_100.obj": (0, ""),
    "thin_plate.obj": (0, ""),
}

# `imd denoise` (the default guided transfer, with the corpus' untrained model: its network is the identity)
# refuses a result it cannot trust: the skinny cylinder's end caps caved in to a cone nearly as deep as the radius
DENOISE_EXPECTED = {
    **EXPECTED,
    "cad_skinny.stl": (2, r"not trustworthy, nothing was written: a vertex moved 0\.0479, beyond the bound 0\.025 "
                          r"\(.* at most 0\.25 × the thinnest extent 0\.1\); the mesh is 100:1 anisotropic"),
    "anisotropic.obj": (0, "1003:1 anisotropic"),
    "anisotropic_100.obj": (0, "100:1 anisotropic"),
    "thin_plate.obj": (0, "100:1 anisotropic"),
}

# `imd repair` rebuilds every input that encloses a volume, so it fixes the topology cases the other commands
# refuse (exit 0, with a word of its notes); unreadable or unusable files stay errors (exit 2, as above)
REPAIR_EXPECTED = {
    **EXPECTED,
    "duplicate_faces.obj": (0, "duplicate"),
    "zero_area.obj": (0, "degenerate"),
    "bowtie.obj": (0, "bow-tie"),
    "nonmanifold_edge.obj": (0, "manifold"),
    "open.obj": (0, "boundary"),
    "two_components.obj": (0, "component"),
    "torus.obj": (0, "genus"),
    "inward.obj": (0, "flipped"),
}


def icosphere_mesh(level=2):
    sys.path.insert(0, str(HERE.parents[1] / "packages" / "icosphere" / "src"))
    import icosphere

    V, F = icosphere.icosphere(level)
    return V * [1.2, 1.0, 0.8], F


def obj(path, V, F, polys=None):
    lines = [f"v {float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in V]
    lines += ["f " + " ".join(str(i + 1) for i in f) for f in (polys if polys is not None else F)]
    path.write_text("\n".join(lines) + "\n")


def obj_variants(V, F) -> dict[str, bytes]:
    """The sphere as OBJ files with a BOM, CRLF, tabs, comments, normals / texture coordinates, colours, relative
    indices, a leading unreferenced vertex: each must read exactly as the plain file (the last one with one vertex
    more, first)."""
    vs = [f"{float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in V]
    fs = [" ".join(str(i + 1) for i in f) for f in F]
    plain = [f"v {v}" for v in vs] + [f"f {f}" for f in fs]
    out = {"bom_crlf.obj": b"\xef\xbb\xbf" + ("\r\n".join(plain) + "\r\n").encode()}
    rows = ["# exported by a hostile tool", "mtllib none.mtl", "o sphere", "g part"]
    for k, v in enumerate(vs):
        rows += [f"\tv\t{v.replace(' ', chr(9))}   # vertex {k + 1}", "vn 0 0 1", "vt 0.5 0.5"]
    rows += ["usemtl skin", "s off"]
    rows += ["f " + " ".join(f"{i + 1}/{i + 1}/{i + 1}" if k % 2 else f"{i + 1}//{i + 1}" for i in f) + "\t# a face"
             for k, f in enumerate(F)]
    out["tabs_comments_vn_vt.obj"] = ("\n".join(rows) + "\n# end\n").encode()
    out["colours.obj"] = ("\n".join([f"v {v} 0.5 0.25 1.0" for v in vs] + [f"f {f}" for f in fs]) + "\n").encode()
    # every face written right after the vertices it uses, with indices counted back from the last vertex so far
    rows, written = [], 0
    for f in F:
        while written <= f.max():
            rows.append(f"v {vs[written]}")
            written += 1
        rows.append("f " + " ".join(str(i - written) for i in f))
    out["relative_index.obj"] = ("\n".join(rows) + "\n").encode()
    out["unreferenced_first.obj"] = ("\n".join(["v 9.0 9.0 9.0"] + [f"v {v}" for v in vs]
                                               + ["f " + " ".join(str(i + 2) for i in f) for f in F]) + "\n").encode()
    return out


def ply_ascii(V, F) -> bytes:
    head = (f"ply\nformat ascii 1.0\nelement vertex {len(V)}\nproperty double x\nproperty double y\n"
            f"property double z\nelement face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n")
    rows = [f"{float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in V] + [f"3 {a} {b} {c}" for a, b, c in F]
    return (head + "\n".join(rows) + "\n").encode()


def off(path, V, F):
    rows = ["OFF", f"{len(V)} {len(F)} 0"] + [f"{float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in V]
    rows += [f"3 {a} {b} {c}" for a, b, c in F]
    path.write_text("\n".join(rows) + "\n")


def ply_binary(V, F) -> bytes:
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(V)}\nproperty double x\nproperty double y\n"
            f"property double z\nelement face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n")
    body = np.asarray(V, "<f8").tobytes()
    rec = np.zeros(len(F), dtype=[("n", "u1"), ("i", "<i4", 3)])
    rec["n"], rec["i"] = 3, F
    return head.encode() + body + rec.tobytes()


def stl_binary(V, F) -> bytes:
    out = bytearray(b"\0" * 80 + struct.pack("<I", len(F)))
    for f in F:
        out += struct.pack("<12fH", 0, 0, 0, *V[f[0]], *V[f[1]], *V[f[2]], 0)
    return bytes(out)


def torus(R=1.0, r=0.35, n=24, m=12):
    u, v = np.meshgrid(np.arange(n) * 2 * np.pi / n, np.arange(m) * 2 * np.pi / m, indexing="ij")
    V = np.stack([(R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u), r * np.sin(v)], -1).reshape(-1, 3)
    idx = np.arange(n * m).reshape(n, m)
    a, b = idx, np.roll(idx, -1, 0)
    c, d = np.roll(b, -1, 1), np.roll(a, -1, 1)
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return V, F


def anisotropic_sphere(level=3, scale=(1000.0, 1.0, 1.0)):
    """The unit icosphere scaled per axis (issue 21, 3: 1000:1:1, 1280 faces)."""
    sys.path.insert(0, str(HERE.parents[1] / "packages" / "icosphere" / "src"))
    import icosphere

    V, F = icosphere.icosphere(level)
    return V * np.asarray(scale), F


def thin_plate(size=(1.0, 1.0, 0.01), edge=0.25):
    """A box, its long sides split to ``edge`` (312 faces, the thin sides slivers): a thin CAD plate."""
    import trimesh
    from trimesh.remesh import subdivide_to_size

    box = trimesh.creation.box(size)
    V, F = subdivide_to_size(box.vertices, box.faces, edge)
    plate = trimesh.Trimesh(V, F, process=True)  # welds the split edges' shared midpoints
    return np.asarray(plate.vertices, dtype=np.float64), np.asarray(plate.faces, dtype=np.int64)


def tetra():
    V = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    F = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    return V, F


def huge_mesh(path: Path, faces: int = 2_000_000) -> Path:
    """A 2M-face closed mesh written as binary PLY (a subdivided-icosahedron-like strip soup is enough: the
    loader must refuse it by its size before doing any work)."""
    n = faces // 2 + 2
    V = np.random.default_rng(0).normal(size=(n, 3))
    F = np.stack([np.arange(faces) % (n - 2), np.arange(faces) % (n - 2) + 1, np.arange(faces) % (n - 2) + 2], 1)
    path.write_bytes(ply_binary(V, F))
    return path


def main() -> None:
    BAD.mkdir(exist_ok=True)
    V, F = icosphere_mesh(2)
    (BAD / "empty.obj").write_bytes(b"")
    (BAD / "no_faces.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    for ext in ("obj", "ply", "stl"):
        (BAD / f"garbage.{ext}").write_bytes(bytes(range(256)) * 4)
    good_ply = ply_binary(V, F)
    (BAD / "truncated.ply").write_bytes(good_ply[: len(good_ply) // 2])
    good_stl = stl_binary(V, F)
    (BAD / "truncated.stl").write_bytes(good_stl[: len(good_stl) // 2 + 7])
    Vn = V.copy()
    Vn[5, 1] = np.nan
    obj(BAD / "nan.obj", Vn, F)
    Vi = V.copy()
    Vi[7, 0] = np.inf
    obj(BAD / "inf.obj", Vi, F)
    Fo = F.copy()
    Fo[3, 1] = len(V) + 10
    off(BAD / "index_out_of_range.off", V, Fo)
    Fneg = F.copy()
    Fneg[4, 2] = -3
    off(BAD / "negative_index.off", V, Fneg)
    obj(BAD / "duplicate_faces.obj", V, np.concatenate([F, F[:1]]))
    Vz = np.concatenate([V, [(V[F[0, 0]] + V[F[0, 1]]) / 2]])
    Fz = np.concatenate([F[1:], [[F[0, 0], len(V), F[0, 2]], [len(V), F[0, 1], F[0, 2]], [F[0, 0], F[0, 1], len(V)]]])
    obj(BAD / "zero_area.obj", Vz, Fz)
    Vt, Ft = tetra()
    obj(BAD / "bowtie.obj", np.concatenate([Vt, Vt[1:] * -1 + [0, 0, 0]]),
        np.concatenate([Ft, np.where(Ft == 0, 0, Ft + 3)]))
    # two tetrahedra sharing the edge (0, 1): closed, one component, but that edge has four faces
    Vm = np.concatenate([Vt, [[3.0, 3.0, -3.0], [3.0, -3.0, 3.0]]])
    remap = np.array([0, 1, 4, 5])
    obj(BAD / "nonmanifold_edge.obj", Vm, np.concatenate([Ft, remap[Ft][:, ::-1]]))
    # a raw CAD tessellation: a long thin cylinder with 1000:1 sliver side triangles
    import trimesh

    cyl = trimesh.creation.cylinder(radius=0.05, height=10.0, sections=64)
    (BAD / "cad_skinny.stl").write_bytes(stl_binary(np.asarray(cyl.vertices), np.asarray(cyl.faces)))
    obj(BAD / "open.obj", V, F[2:])
    obj(BAD / "two_components.obj", np.concatenate([V, V + 5]), np.concatenate([F, F + len(V)]))
    obj(BAD / "torus.obj", *torus())
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    obj(BAD / "quads.obj", cube, None, polys=quads)
    obj(BAD / "unreferenced.obj", np.concatenate([V, [[9.0, 9.0, 9.0]]]), F)
    obj(BAD / "inward.obj", V, F[:, ::-1])
    (BAD / "scale_1e30.ply").write_bytes(ply_binary(V * 1e30, F))
    (BAD / "scale_1e-30.ply").write_bytes(ply_binary(V * 1e-30, F))
    (BAD / "scale_1e200.ply").write_bytes(ply_binary(V * 1e200, F))
    (BAD / "scale_1e-200.ply").write_bytes(ply_binary(V * 1e-200, F))
    for name, data in obj_variants(V, F).items():
        (BAD / name).write_bytes(data)
    Fz0 = F.copy()
    Fz0[5, 0] = -1  # written as index 0 (line 162 + 6)
    obj(BAD / "index_zero.obj", V, Fz0)
    Fr = F.copy()
    Fr[3, 1] = len(V) + 10  # written as 173 (line 162 + 4)
    obj(BAD / "index_out_of_range.obj", V, Fr)
    obj(BAD / "anisotropic.obj", *anisotropic_sphere())
    obj(BAD / "anisotropic_100.obj", *anisotropic_sphere(2, (100.0, 1.0, 1.0)))
    obj(BAD / "thin_plate.obj", *thin_plate())
    (BAD / "truncated_ascii.ply").write_bytes(ply_ascii(V, F)[: -sum(len(f"3 {a} {b} {c}\n") for a, b, c in F[-20:])])
    missing = set(EXPECTED) - {p.name for p in BAD.iterdir()}
    if missing:
        raise SystemExit(f"not generated: {sorted(missing)}")
    print(f"wrote {len(EXPECTED)} cases to {BAD}")


if __name__ == "__main__":
    main()
