#!/usr/bin/env python3
"""Checks sanding's VTK files with readers we did not write.

Usage: check_vtk.py [FILE ...] EXPECTED.json

EXPECTED.json maps file names (relative to the JSON's folder) to what each must hold:
point count, points, cells (type and connectivity), point and cell arrays with values.
With FILEs, exactly those are checked (each must have an entry); without, every entry.

* .vtu files are read with meshio.
* .vtp files (PolyData, which meshio does not read) are read with VTK's own
  vtkXMLPolyDataReader when the `vtk` package is installed; otherwise their XML is parsed
  here (xml.etree + base64 + numpy), which checks the envelope while meshio has already
  checked the same arrays in the .vtu twin of each .vtp file.
* .pvd collections are parsed as XML; every referenced file must exist.

Exit status 0 when everything matches, 1 on a mismatch, 2 when meshio/numpy is missing.
"""

import base64
import json
import os
import sys
import xml.etree.ElementTree as ET

try:
    import numpy as np
    import meshio
except ImportError as e:  # the Rust test turns this into a clear failure
    sys.stderr.write(
        f"check_vtk.py: {e}. Install the readers with "
        "`python3 -m pip install meshio numpy`.\n"
    )
    sys.exit(2)

MESHIO_TYPES = {1: "vertex", 3: "line", 12: "hexahedron"}
failures = []


def fail(msg):
    failures.append(msg)


def same(name, got, want):
    got = np.asarray(got, dtype=float).ravel()
    want = np.asarray(want, dtype=float).ravel()
    if got.shape != want.shape:
        fail(f"{name}: shape {got.shape}, expected {want.shape}")
    elif not np.array_equal(got, want, equal_nan=True):
        d = np.nanmax(np.abs(got - want))
        fail(f"{name}: values differ (max |diff| {d:g})")


def check_empty_vtu(path, spec):
    # meshio cannot read a mesh without cells (IndexError in vtk_cells_from_data); check
    # the envelope and the array names of such a file from its XML.
    tag = os.path.basename(path)
    piece = ET.parse(path).getroot().find("UnstructuredGrid/Piece")
    if piece.get("NumberOfPoints") != "0" or piece.get("NumberOfCells") != "0":
        fail(f"{tag}: expected an empty piece")
    names = sorted(da.get("Name") for da in piece.findall("PointData/DataArray"))
    if names != sorted(spec["point_data"]):
        fail(f"{tag}: point arrays {names}")
    cells = sorted(da.get("Name") for da in piece.findall("Cells/DataArray"))
    if cells != ["connectivity", "offsets", "types"]:
        fail(f"{tag}: cell arrays {cells}")


def check_vtu(path, spec):
    if spec["n_cells"] == 0:
        return check_empty_vtu(path, spec)
    m = meshio.read(path, file_format="vtu")
    tag = os.path.basename(path)
    if len(m.points) != spec["n_points"]:
        fail(f"{tag}: {len(m.points)} points, expected {spec['n_points']}")
    same(f"{tag} points", m.points, spec["points"])
    want_type = MESHIO_TYPES[spec["cell_type"]]
    blocks = [c for c in m.cells if len(c.data)]
    if spec["n_cells"] == 0:
        if blocks:
            fail(f"{tag}: expected no cells")
    else:
        if len(blocks) != 1 or blocks[0].type != want_type:
            fail(f"{tag}: cells {[(c.type, len(c.data)) for c in m.cells]}, expected {want_type}")
        else:
            same(f"{tag} connectivity", blocks[0].data, spec["connectivity"])
            if want_type == "hexahedron":
                p = m.points[blocks[0].data]
                vol = np.einsum(
                    "ij,ij->i",
                    p[:, 1] - p[:, 0],
                    np.cross(p[:, 3] - p[:, 0], p[:, 4] - p[:, 0]),
                )
                if not np.all(vol > 0):
                    fail(f"{tag}: {np.sum(vol <= 0)} hexahedra with non-positive volume")
    if sorted(m.point_data) != sorted(spec["point_data"]):
        fail(f"{tag}: point arrays {sorted(m.point_data)}, expected {sorted(spec['point_data'])}")
    for name, want in spec["point_data"].items():
        if name in m.point_data:
            same(f"{tag} point_data[{name}]", m.point_data[name], want)
    got_cd = {k: np.concatenate([np.asarray(b).ravel() for b in v]) for k, v in m.cell_data.items()}
    if sorted(got_cd) != sorted(spec["cell_data"]):
        fail(f"{tag}: cell arrays {sorted(got_cd)}, expected {sorted(spec['cell_data'])}")
    for name, want in spec["cell_data"].items():
        if name in got_cd:
            same(f"{tag} cell_data[{name}]", got_cd[name], want)


NUMPY = {"Float64": "<f8", "Int64": "<i8", "Int32": "<i4", "UInt8": "u1"}


def decode(da, header):
    fmt = da.get("format")
    dtype = NUMPY[da.get("type")]
    text = (da.text or "").strip()
    if fmt == "ascii":
        return np.array(text.split(), dtype=float)
    raw = base64.b64decode(text)
    n = int(np.frombuffer(raw[:8], "<u8")[0]) if header == "UInt64" else int(np.frombuffer(raw[:4], "<u4")[0])
    skip = 8 if header == "UInt64" else 4
    body = raw[skip:skip + n]
    if len(body) != n:
        fail(f"binary block shorter than its header says ({len(body)} < {n})")
    return np.frombuffer(body, dtype).astype(float)


def check_vtp_with_vtk(path, spec):
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader
    from vtkmodules.util.numpy_support import vtk_to_numpy

    r = vtkXMLPolyDataReader()
    r.SetFileName(path)
    r.Update()
    pd = r.GetOutput()
    tag = os.path.basename(path) + " (vtk)"
    if pd.GetNumberOfPoints() != spec["n_points"]:
        fail(f"{tag}: {pd.GetNumberOfPoints()} points")
    if spec["n_points"]:
        same(f"{tag} points", vtk_to_numpy(pd.GetPoints().GetData()), spec["points"])
    for name, want in spec["point_data"].items():
        arr = pd.GetPointData().GetArray(name)
        if arr is None:
            fail(f"{tag}: no point array {name}")
        else:
            same(f"{tag} point_data[{name}]", vtk_to_numpy(arr), want)
    cells = pd.GetVerts() if spec["cell_type"] == 1 else pd.GetLines()
    if cells.GetNumberOfCells() != spec["n_cells"]:
        fail(f"{tag}: {cells.GetNumberOfCells()} cells, expected {spec['n_cells']}")


def check_vtp(path, spec):
    tag = os.path.basename(path)
    root = ET.parse(path).getroot()
    if root.get("type") != "PolyData":
        fail(f"{tag}: VTKFile type {root.get('type')}")
        return
    header = root.get("header_type", "UInt32")
    piece = root.find("PolyData/Piece")
    np_ = int(piece.get("NumberOfPoints"))
    if np_ != spec["n_points"]:
        fail(f"{tag}: NumberOfPoints {np_}, expected {spec['n_points']}")
    kind = "Verts" if spec["cell_type"] == 1 else "Lines"
    attr = "NumberOf" + kind
    if int(piece.get(attr)) != spec["n_cells"]:
        fail(f"{tag}: {attr} {piece.get(attr)}, expected {spec['n_cells']}")
    same(f"{tag} points", decode(piece.find("Points/DataArray"), header), spec["points"])
    arrays = {da.get("Name"): da for da in piece.findall(f"{kind}/DataArray")}
    if set(arrays) != {"connectivity", "offsets"}:
        fail(f"{tag}: {kind} arrays {sorted(arrays)}")
    else:
        same(f"{tag} connectivity", decode(arrays["connectivity"], header), spec["connectivity"])
        per = 1 if spec["cell_type"] == 1 else 2
        same(f"{tag} offsets", decode(arrays["offsets"], header), np.arange(1, spec["n_cells"] + 1) * per)
    got = {da.get("Name"): da for da in piece.findall("PointData/DataArray")}
    if sorted(got) != sorted(spec["point_data"]):
        fail(f"{tag}: point arrays {sorted(got)}, expected {sorted(spec['point_data'])}")
    for name, want in spec["point_data"].items():
        if name in got:
            same(f"{tag} point_data[{name}]", decode(got[name], header), want)
    try:
        import vtkmodules  # noqa: F401
    except ImportError:
        return
    check_vtp_with_vtk(path, spec)


def check_pvd(path, spec):
    tag = os.path.basename(path)
    root = ET.parse(path).getroot()
    ds = root.findall("Collection/DataSet")
    got = [(float(d.get("timestep")), d.get("file")) for d in ds]
    want = [(float(t), f) for t, f in spec["entries"]]
    if got != want:
        fail(f"{tag}: entries {got}, expected {want}")
    for _, f in got:
        if not os.path.exists(os.path.join(os.path.dirname(path), f)):
            fail(f"{tag}: {f} does not exist")


def main():
    if len(sys.argv) < 2:
        sys.stderr.write(__doc__)
        sys.exit(2)
    expected = sys.argv[-1]
    base = os.path.dirname(os.path.abspath(expected))
    with open(expected) as fh:
        spec = json.load(fh)
    if len(sys.argv) > 2:
        todo = []
        for f in sys.argv[1:-1]:
            name = os.path.basename(f)
            if name not in spec["files"]:
                fail(f"{f}: no entry in {expected}")
            else:
                todo.append((os.path.abspath(f), name, spec["files"][name]))
    else:
        todo = [(os.path.join(base, n), n, s) for n, s in spec["files"].items()]
    checked = 0
    for path, name, s in todo:
        if name.endswith(".vtu"):
            check_vtu(path, s)
        elif name.endswith(".vtp"):
            check_vtp(path, s)
        elif name.endswith(".pvd"):
            check_pvd(path, s)
        else:
            fail(f"unknown file kind {name}")
        checked += 1
    for f in failures:
        print("MISMATCH", f)
    print(f"check_vtk.py: {checked} files (meshio {meshio.__version__}), {len(failures)} mismatches")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
