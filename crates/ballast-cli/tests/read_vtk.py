#!/usr/bin/env python3
"""Independent check of the VTK files written by ballast-cli (src/vtk.rs).

Usage:
    read_vtk.py FILE.vtp|FILE.pvd [EXPECTED.json]

The .vtp files are read with VTK's own XML PolyData reader (the one ParaView uses), from the
`vtk` Python package. meshio (5.3.5) was tried first but has no PolyData reader at all: it
refuses ".vtp" ("Could not deduce file format") and its VTU reader rejects
type="PolyData". The .pvd collection is plain XML and is parsed with ElementTree; every data
set it lists is then read with VTK as well.

Without EXPECTED.json the script prints what it read. With it, it also compares:
    {
      "collection": [{"time": t, "file": "relative.vtp"}, ...],      # for a .pvd
      "files": {
        "relative-or-base-name.vtp": {
          "points": [[x, y], ...],                 # per cell, in order, not shared
          "cells": [[point index, ...], ...],
          "id": [...], "velocity": [[vx, vy], ...],
          "angular_velocity": [...], "force": [...]
        }
      }
    }
Floating-point values must match exactly: the writer emits shortest round-trip decimals.
Exit status 0 when everything read matches, 1 otherwise (messages on stderr).
"""

import json
import os
import sys
import xml.etree.ElementTree as ElementTree

from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonCore import vtkIdList
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

FAILURES = []


def fail(message):
    FAILURES.append(message)
    print("MISMATCH: " + message, file=sys.stderr)


def read_polydata(path):
    """Reads a .vtp with VTK, turning reader errors (printed, not raised, by VTK) into failures."""
    errors = []
    reader = vtkXMLPolyDataReader()
    reader.AddObserver("ErrorEvent", lambda obj, event: errors.append(event))
    reader.SetFileName(path)
    reader.Update()
    if errors or reader.GetErrorCode() != 0:
        fail(f"{path}: VTK reader reported errors {errors} (code {reader.GetErrorCode()})")
    return reader.GetOutput()


def describe(path, polydata):
    """Summarises a data set as plain Python lists."""
    points = vtk_to_numpy(polydata.GetPoints().GetData()) if polydata.GetPoints() else []
    cells = []
    polys = polydata.GetPolys()
    polys.InitTraversal()
    ids = vtkIdList()
    while polys.GetNextCell(ids):
        cells.append([ids.GetId(k) for k in range(ids.GetNumberOfIds())])
    arrays = {}
    cell_data = polydata.GetCellData()
    for index in range(cell_data.GetNumberOfArrays()):
        array = cell_data.GetArray(index)
        arrays[array.GetName()] = {
            "type": array.GetDataTypeAsString(),
            "components": array.GetNumberOfComponents(),
            "values": vtk_to_numpy(array).tolist(),
        }
    summary = {
        "points": [list(map(float, p)) for p in points],
        "cells": cells,
        "arrays": arrays,
        "n_polys": polydata.GetNumberOfPolys(),
        "n_cells": polydata.GetNumberOfCells(),
    }
    sizes = sorted({len(cell) for cell in cells})
    print(
        f"{os.path.basename(path)}: points={len(summary['points'])} cells={summary['n_cells']} "
        f"polys={summary['n_polys']} vertex_counts={[len(c) for c in cells]} sizes={sizes} "
        f"arrays={sorted(arrays)}"
    )
    return summary


def check_polydata(path, summary, expected):
    name = os.path.basename(path)
    exp_cells = expected["cells"]
    if summary["n_cells"] != len(exp_cells) or summary["n_polys"] != len(exp_cells):
        fail(f"{name}: {summary['n_cells']} cells / {summary['n_polys']} polys, expected {len(exp_cells)}")
    if summary["cells"] != exp_cells:
        fail(f"{name}: connectivity {summary['cells']} != {exp_cells}")
    exp_points = [[x, y, 0.0] for x, y in expected["points"]]
    if summary["points"] != exp_points:
        fail(f"{name}: points differ: read {summary['points'][:4]}..., expected {exp_points[:4]}...")
    arrays = summary["arrays"]
    wanted = {
        "id": ("long long", 1, expected["id"]),
        "velocity": ("double", 3, [[vx, vy, 0.0] for vx, vy in expected["velocity"]]),
        "angular_velocity": ("double", 1, expected["angular_velocity"]),
        "force": ("double", 1, expected["force"]),
    }
    for array_name, (vtk_type, components, values) in wanted.items():
        array = arrays.get(array_name)
        if array is None:
            fail(f"{name}: cell array {array_name!r} missing (have {sorted(arrays)})")
            continue
        if array["components"] != components:
            fail(f"{name}: {array_name} has {array['components']} components, expected {components}")
        # VTK names Int64 "long long" or "vtkIdType"-like aliases depending on platform.
        accepted_types = {"long long", "long", "idtype"} if vtk_type == "long long" else {vtk_type}
        if array["type"] not in accepted_types:
            fail(f"{name}: {array_name} has type {array['type']}, expected {vtk_type}")
        if array["values"] != values:
            fail(f"{name}: {array_name} = {array['values']}, expected {values}")


def check_collection(path, expected):
    root = ElementTree.parse(path).getroot()
    if root.tag != "VTKFile" or root.get("type") != "Collection":
        fail(f"{path}: root is {root.tag} type={root.get('type')}, expected a VTKFile Collection")
    data_sets = root.findall("./Collection/DataSet")
    listed = [{"time": float(d.get("timestep")), "file": d.get("file")} for d in data_sets]
    print(f"{os.path.basename(path)}: {len(listed)} data sets, times={[e['time'] for e in listed]}")
    if expected is not None and listed != expected.get("collection", listed):
        fail(f"{path}: collection {listed} != {expected['collection']}")
    base = os.path.dirname(os.path.abspath(path))
    for entry in listed:
        data_path = os.path.join(base, entry["file"])
        if not os.path.isfile(data_path):
            fail(f"{path}: listed file {entry['file']} does not exist")
            continue
        check_file(data_path, expected)


def check_file(path, expected):
    summary = describe(path, read_polydata(path))
    if expected is None:
        return
    files = expected.get("files", {})
    relative = os.path.basename(path)
    entry = files.get(relative)
    if entry is None:
        fail(f"{relative}: no expected values given")
        return
    check_polydata(path, summary, entry)


def main(argv):
    if len(argv) not in (2, 3):
        print(__doc__, file=sys.stderr)
        return 2
    path = argv[1]
    expected = None
    if len(argv) == 3:
        with open(argv[2], encoding="utf-8") as handle:
            expected = json.load(handle)
    if path.endswith(".pvd"):
        check_collection(path, expected)
    else:
        check_file(path, expected)
    if FAILURES:
        print(f"{len(FAILURES)} mismatch(es)", file=sys.stderr)
        return 1
    print("OK")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
