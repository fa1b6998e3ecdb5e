"""VTK datasets (.vtp, .vtu, .vtkhdf) and ParaView time series (.pvd).

| file part              | where in VTK                | content                                |
|------------------------|-----------------------------|----------------------------------------|
| positions              | points                      | (N, 3) float64                         |
| one array per param    | point data, named as param  | (N,) float64, bit-exact                |
| ``uv``                 | point data (also TCoords)   | (N, 2) float64                         |
| ``frame``              | point data                  | (N,) int64 (.vtp/.vtu time series)     |
| faces                  | triangle cells              | else one vertex cell per sample        |
| ``model``              | field data, string          | BRDF model name                        |
| ``param_names``        | field data, strings         | the parameter order                    |
| ``frame_times``        | field data, float64         | with ``frame``                         |
| ``grid_shape``         | field data, int64 (2)       | texture-like data                      |
| extras                 | point or field data         | kept; ``appedit_extras`` JSON: shapes  |

A ``.pvd`` holds one ``.vtp`` per frame (folder ``<stem>_frames/`` next to
it) with each frame's time, as ParaView writes and reads it. A ``.vtkhdf``
(VTK's HDF5 format) holds the same arrays as a ``.vtp`` in one file (a time
series through the point array ``frame``, not VTKHDF's own "Steps").
Files are written by VTK's own writers (XML: binary, zlib), so ParaView
opens them.
On read, polygons are fan-triangulated; cells other than vertices,
triangles, quads and polygons are ignored (their points still are samples).
VTK is imported inside the functions: it is heavy and optional.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from appedit_viz.core.atomic import atomic_path, write_text_atomic
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.errors import InputError
from appedit_viz.core.formats import DatasetFormat, check_options

KINDS = {".vtp": "PolyData", ".vtu": "UnstructuredGrid"}
RESERVED_POINT = ("uv", "frame")
RESERVED_FIELD = ("model", "param_names", "frame_times", "grid_shape", "TimeValue",
                  "appedit_extras")
VTK_VERTEX, VTK_POLY_VERTEX, VTK_TRIANGLE, VTK_QUAD, VTK_POLYGON = 1, 2, 5, 9, 7


class VtkFormat(DatasetFormat):
    name = "vtk"
    description = "VTK PolyData/UnstructuredGrid (.vtp/.vtu/.vtkhdf), ParaView series (.pvd)"
    extensions = (".vtp", ".vtu", ".pvd", ".vtkhdf")
    priority = 10
    can_write = True

    def read(self, path: Path, **options) -> MaterialDataset:
        path = Path(path)
        check_options(options, (), path)
        _check_file(path)
        try:
            if path.suffix.lower() == ".pvd":
                return read_pvd(path)
            ds = _dataset_from_vtk(_read_vtk(path))
            ds.extras.pop("appedit_order", None)  # a frame of a .pvd read on its own
            return ds
        except InputError as err:
            raise err.with_path(path) from None

    def write(self, path: Path, dataset: MaterialDataset, **options) -> None:
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".pvd":
            write_pvd(path, dataset)
        elif suffix in KINDS or suffix == ".vtkhdf":
            write_vtk(path, dataset)
        else:
            raise InputError(f"cannot write '{suffix}' (use .vtp, .vtu, .vtkhdf or .pvd)", path)


# -- reading ---------------------------------------------------------------------

def _check_file(path: Path) -> None:
    if not path.exists():
        raise InputError("no such file", path)
    if path.is_dir():
        raise InputError("is a folder, not a VTK file", path)


def _header_kind(path: Path) -> str:
    """The VTKFile type attribute, from the first bytes (cheap, clear errors)."""
    with open(path, "rb") as fh:
        head = fh.read(4096).decode("latin-1")
    start = head.find("<VTKFile")
    if start < 0:
        raise InputError("not a VTK XML file (no <VTKFile> header)", path)
    tag = head[start:head.find(">", start)]
    for kind in ("PolyData", "UnstructuredGrid", "Collection"):
        if f'type="{kind}"' in tag:
            return kind
    raise InputError(f"unsupported VTK XML file type in '{tag[:80]}'", path)


@contextlib.contextmanager
def _quiet_vtk() -> Iterator[None]:
    """Keep VTK's own error prints off the terminal; we raise InputError instead."""
    from vtkmodules.vtkCommonCore import vtkLogger, vtkOutputWindow, vtkStringOutputWindow

    previous = vtkOutputWindow.GetInstance()
    verbosity = vtkLogger.GetCurrentVerbosityCutoff()
    vtkOutputWindow.SetInstance(vtkStringOutputWindow())
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_OFF)
    try:
        yield
    finally:
        vtkOutputWindow.SetInstance(previous)
        vtkLogger.SetStderrVerbosity(verbosity)


def _reader_for(path: Path):
    """The VTK reader for ``path`` after a cheap look at its first bytes."""
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader, vtkXMLUnstructuredGridReader

    if path.suffix.lower() == ".vtkhdf":
        from vtkmodules.vtkIOHDF import vtkHDFReader

        with open(path, "rb") as fh:
            if fh.read(8) != b"\x89HDF\r\n\x1a\n":
                raise InputError("not an HDF5 file (no HDF5 signature)", path)
        return vtkHDFReader(), "VTKHDF"
    kind = _header_kind(path)
    expected = KINDS.get(path.suffix.lower())
    if kind != expected:
        raise InputError(f"holds VTK {kind}, but a '{path.suffix}' file must hold {expected}",
                         path)
    reader = vtkXMLPolyDataReader() if kind == "PolyData" else vtkXMLUnstructuredGridReader()
    return reader, kind


def _read_vtk(path: Path):
    from vtkmodules.vtkCommonCore import vtkCommand

    reader, kind = _reader_for(path)
    failed: list[bool] = []
    reader.AddObserver(vtkCommand.ErrorEvent, lambda *_: failed.append(True))
    reader.SetFileName(os.fspath(path))
    with _quiet_vtk():
        reader.Update()
        data = reader.GetOutputDataObject(0)
    if failed or reader.GetErrorCode() or data is None or not hasattr(data, "GetPoints"):
        raise InputError(f"not a readable VTK {kind} file (truncated or corrupt)", path)
    return data


def _numpy(array) -> np.ndarray:
    from vtkmodules.util.numpy_support import vtk_to_numpy

    return np.array(vtk_to_numpy(array), copy=True)


def _field_strings(data, name: str) -> list[str] | None:
    arr = data.GetFieldData().GetAbstractArray(name)
    if arr is None:
        return None
    return [arr.GetValue(i) for i in range(arr.GetNumberOfValues())]


def _field_numbers(data, name: str) -> np.ndarray | None:
    arr = data.GetFieldData().GetArray(name)
    return None if arr is None else _numpy(arr)


def _dataset_from_vtk(data) -> MaterialDataset:
    n = data.GetNumberOfPoints()
    if n == 0:
        raise InputError("has no points")
    model, names = _field_strings(data, "model"), _field_strings(data, "param_names")
    if not model or not names:
        raise InputError("has no 'model'/'param_names' field data (not an appedit-viz material)")
    pdata = data.GetPointData()
    params = np.column_stack([_point_param(pdata, name) for name in names])
    bad = ~np.isfinite(params)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise InputError(f"non-finite value in point array '{names[j]}' at point {i}")
    frame = _point_array(pdata, "frame")
    frame_times = None if frame is None else _field_numbers(data, "frame_times")
    grid = _field_numbers(data, "grid_shape")
    return MaterialDataset(
        model=model[0], param_names=tuple(names), params=params,
        positions=_numpy(data.GetPoints().GetData()).astype(np.float64),
        frame=None if frame is None else frame.astype(np.int64).ravel(),
        frame_times=frame_times, grid_shape=None if grid is None else tuple(grid),
        faces=_faces(data), uv=_point_array(pdata, "uv"),
        extras=_extras(data, set(names)),
    )


def _point_param(pdata, name: str) -> np.ndarray:
    arr = pdata.GetArray(name)
    if arr is None:
        raise InputError(f"point array for parameter '{name}' is missing")
    if arr.GetNumberOfComponents() != 1:
        raise InputError(f"point array '{name}' has {arr.GetNumberOfComponents()} components, "
                         "expected 1")
    return _numpy(arr).astype(np.float64)


def _point_array(pdata, name: str) -> np.ndarray | None:
    arr = pdata.GetArray(name)
    return None if arr is None else _numpy(arr)


def _faces(data) -> np.ndarray | None:
    """Triangles of the data set (polygons fan-triangulated), or None."""
    from vtkmodules.vtkCommonDataModel import vtkPolyData

    if isinstance(data, vtkPolyData):
        polys = data.GetPolys()
        if polys.GetNumberOfCells() == 0:
            return None
        offsets = _numpy(polys.GetOffsetsArray())
        conn = _numpy(polys.GetConnectivityArray())
        return _fan(offsets, conn, np.ones(len(offsets) - 1, dtype=bool))
    if data.GetNumberOfCells() == 0:
        return None
    types = _numpy(data.GetCellTypes() if _vtk_at_least(9, 6) else data.GetCellTypesArray())
    cells = data.GetCells()
    offsets, conn = _numpy(cells.GetOffsetsArray()), _numpy(cells.GetConnectivityArray())
    surface = np.isin(types, (VTK_TRIANGLE, VTK_QUAD, VTK_POLYGON))
    return _fan(offsets, conn, surface) if surface.any() else None


def _vtk_at_least(major: int, minor: int) -> bool:
    from vtkmodules.vtkCommonCore import vtkVersion

    return (vtkVersion.GetVTKMajorVersion(), vtkVersion.GetVTKMinorVersion()) >= (major, minor)


def _fan(offsets: np.ndarray, conn: np.ndarray, keep: np.ndarray) -> np.ndarray:
    sizes = np.diff(offsets)
    tris = [conn[offsets[:-1][keep & (sizes == 3)][:, None] + np.arange(3)]]
    for c in np.flatnonzero(keep & (sizes > 3)):
        ids = conn[offsets[c]:offsets[c + 1]]
        tris.append(np.column_stack([np.full(len(ids) - 2, ids[0]), ids[1:-1], ids[2:]]))
    return np.concatenate(tris).astype(np.int64).reshape(-1, 3)


def _extras(data, params: set[str]) -> dict[str, np.ndarray]:
    meta_text = _field_strings(data, "appedit_extras")
    meta = json.loads(meta_text[0]) if meta_text else {}
    out: dict[str, np.ndarray] = {}
    pdata, fdata = data.GetPointData(), data.GetFieldData()
    for holder, reserved in ((pdata, params | set(RESERVED_POINT)), (fdata, set(RESERVED_FIELD))):
        for i in range(holder.GetNumberOfArrays()):
            arr = holder.GetAbstractArray(i)
            name = arr.GetName() if arr is not None else None
            if not name or name in reserved:
                continue
            if arr.IsNumeric():
                out[name] = _restore(_numpy(arr), meta.get(name))
            elif name in meta:  # our string extras; foreign string arrays are skipped
                values = [arr.GetValue(k) for k in range(arr.GetNumberOfValues())]
                out[name] = _restore(np.array(values), meta[name])
    return out


def _restore(values: np.ndarray, info: dict | None) -> np.ndarray:
    if not info:
        return values
    return values.astype(info["dtype"]).reshape(info["shape"])


def _reordered(ds: MaterialDataset, order: np.ndarray) -> MaterialDataset:
    """``ds`` with its samples in ``order`` (faces renumbered)."""
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    n = ds.n_samples
    extras = {k: (v[order] if v.ndim and len(v) == n else v) for k, v in ds.extras.items()}
    return MaterialDataset(
        model=ds.model, param_names=ds.param_names, params=ds.params[order],
        positions=ds.positions[order], frame=None if ds.frame is None else ds.frame[order],
        frame_times=ds.frame_times, grid_shape=ds.grid_shape,
        faces=None if ds.faces is None else inverse[ds.faces],
        uv=None if ds.uv is None else ds.uv[order], extras=extras,
    )


# -- writing ---------------------------------------------------------------------

def _vtk_array(values: np.ndarray, name: str):
    from vtkmodules.util.numpy_support import numpy_to_vtk

    values = np.ascontiguousarray(values)
    if values.dtype == bool:
        values = values.astype(np.uint8)
    arr = numpy_to_vtk(values, deep=True)
    arr.SetName(name)
    return arr


def _string_array(name: str, values: list[str]):
    from vtkmodules.vtkCommonCore import vtkStringArray

    arr = vtkStringArray()
    arr.SetName(name)
    for v in values:
        arr.InsertNextValue(v)
    return arr


def to_vtk(ds: MaterialDataset, with_frame: bool = True, unstructured: bool = False):
    """A vtkPolyData (or vtkUnstructuredGrid) holding every part of ``ds``."""
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import vtkPolyData, vtkUnstructuredGrid

    data = vtkUnstructuredGrid() if unstructured else vtkPolyData()
    points = vtkPoints()
    points.SetData(_vtk_array(ds.positions, "Points"))
    data.SetPoints(points)
    _set_cells(data, ds, unstructured)
    _set_point_data(data.GetPointData(), ds, with_frame)
    _set_field_data(data.GetFieldData(), ds, with_frame)
    return data


def _set_cells(data, ds: MaterialDataset, unstructured: bool) -> None:
    from vtkmodules.vtkCommonDataModel import vtkCellArray

    if ds.faces is not None and len(ds.faces):
        ids, size, kind = ds.faces, 3, VTK_TRIANGLE
    else:
        ids, size, kind = np.arange(ds.n_samples)[:, None], 1, VTK_VERTEX
    cells = vtkCellArray()
    offsets = np.arange(0, ids.size + 1, size, dtype=np.int64)
    cells.SetData(_vtk_array(offsets, "offsets"), _vtk_array(ids.ravel().astype(np.int64), "c"))
    if unstructured:
        data.SetCells(kind, cells)
    elif kind == VTK_TRIANGLE:
        data.SetPolys(cells)
    else:
        data.SetVerts(cells)


def _set_point_data(pdata, ds: MaterialDataset, with_frame: bool) -> None:
    for j, name in enumerate(ds.param_names):
        pdata.AddArray(_vtk_array(ds.params[:, j], name))
    if ds.uv is not None:
        pdata.SetTCoords(_vtk_array(ds.uv, "uv"))
    if with_frame and ds.frame is not None:
        pdata.AddArray(_vtk_array(ds.frame, "frame"))
    for name, values in ds.extras.items():
        if _is_point_extra(values, ds.n_samples):
            arr = _vtk_array(values.reshape(len(values), -1), name)
            pdata.AddArray(arr)
            if name == "normals" and values.shape[1:] == (3,):
                pdata.SetNormals(arr)


def _is_point_extra(values: np.ndarray, n: int) -> bool:
    return values.dtype.kind in "biuf" and values.ndim > 0 and len(values) == n


def _set_field_data(fdata, ds: MaterialDataset, with_frame: bool) -> None:
    fdata.AddArray(_string_array("model", [ds.model]))
    fdata.AddArray(_string_array("param_names", list(ds.param_names)))
    if with_frame and ds.frame_times is not None:
        fdata.AddArray(_vtk_array(ds.frame_times, "frame_times"))
    if ds.grid_shape is not None:
        fdata.AddArray(_vtk_array(np.array(ds.grid_shape, dtype=np.int64), "grid_shape"))
    meta = {}
    for name, values in ds.extras.items():
        if values.dtype.kind in "US":
            fdata.AddArray(_string_array(name, [str(v) for v in values.ravel()]))
        elif values.dtype.kind not in "biuf":
            raise InputError(f"extra '{name}' has dtype {values.dtype}: VTK files keep "
                             "numbers and strings only")
        elif not _is_point_extra(values, ds.n_samples):
            fdata.AddArray(_vtk_array(np.atleast_1d(values).ravel(), name))
        meta[name] = {"dtype": values.dtype.str, "shape": list(values.shape)}
    if meta:
        fdata.AddArray(_string_array("appedit_extras", [json.dumps(meta)]))


def _writer_for(path: Path):
    from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter, vtkXMLUnstructuredGridWriter

    if path.suffix.lower() == ".vtkhdf":
        from vtkmodules.vtkIOHDF import vtkHDFWriter

        writer = vtkHDFWriter()
        writer.SetCompressionLevel(4)
        return writer
    writer = (vtkXMLUnstructuredGridWriter() if path.suffix.lower() == ".vtu"
              else vtkXMLPolyDataWriter())
    writer.SetDataModeToAppended()
    writer.EncodeAppendedDataOff()
    writer.SetHeaderTypeToUInt64()
    return writer


def _write_data(path: Path, data) -> None:
    writer = _writer_for(path)
    with atomic_path(path) as tmp:
        writer.SetFileName(os.fspath(tmp))
        writer.SetInputData(data)
        with _quiet_vtk():
            ok = writer.Write()
        if ok != 1:
            raise InputError("VTK could not write this file", path)


def write_vtk(path: str | os.PathLike, ds: MaterialDataset) -> None:
    """One .vtp/.vtu holding everything (time series via the point array ``frame``)."""
    path = Path(path)
    _write_data(path, to_vtk(ds, unstructured=path.suffix.lower() == ".vtu"))


# -- ParaView collections (.pvd) ----------------------------------------------------

def frame_dataset(ds: MaterialDataset, f: int) -> MaterialDataset:
    """The samples of frame ``f`` alone (faces within it renumbered), with ``appedit_order``."""
    idx = ds.frame_samples(f)
    local = np.full(ds.n_samples, -1, dtype=np.int64)
    local[idx] = np.arange(len(idx))
    faces = None
    if ds.faces is not None:
        inside = (local[ds.faces] >= 0).all(axis=1)
        faces = local[ds.faces[inside]]
    n = ds.n_samples
    extras = {k: v[idx] for k, v in ds.extras.items() if _is_point_extra(v, n)}
    extras["appedit_order"] = idx.astype(np.int64)
    return MaterialDataset(
        model=ds.model, param_names=ds.param_names, params=ds.params[idx],
        positions=ds.positions[idx], grid_shape=ds.grid_shape, faces=faces,
        uv=None if ds.uv is None else ds.uv[idx], extras=extras,
    )


def write_pvd(path: str | os.PathLike, ds: MaterialDataset) -> None:
    """One .vtp per frame in ``<stem>_frames/``, then the .pvd (the commit point)."""
    path = Path(path)
    folder = path.with_name(f"{path.stem}_frames")
    times = ds.frame_times if ds.frame_times is not None else np.zeros(1)
    entries = []
    for f, t in enumerate(times):
        name = f"{path.stem}_{f:04d}.vtp"
        if not len(ds.frame_samples(f)):
            raise InputError(f"frame {f} has no samples; a .pvd needs samples in every frame",
                             path)
        data = to_vtk(frame_dataset(ds, f), with_frame=False)
        fdata = data.GetFieldData()
        fdata.AddArray(_vtk_array(np.array([t]), "TimeValue"))
        if ds.frame_times is not None:  # marks a time series (even of one frame)
            fdata.AddArray(_vtk_array(ds.frame_times, "frame_times"))
        _write_data(folder / name, data)
        entries.append(f'    <DataSet timestep="{float(t)!r}" group="" part="0" '
                       f'file="{folder.name}/{name}"/>')
    write_text_atomic(path, _pvd_text(entries, ds))


def _pvd_text(entries: list[str], ds: MaterialDataset) -> str:
    head = ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" '
            'byte_order="LittleEndian">\n')
    meta = f"  <!-- appedit-viz material: model {ds.model}, {ds.n_samples} samples -->\n"
    return head + meta + "  <Collection>\n" + "\n".join(entries) + "\n  </Collection>\n</VTKFile>\n"


def _pvd_entries(path: Path) -> list[tuple[float, Path]]:
    import xml.etree.ElementTree as ET  # here: every command loads this plugin, few read .pvd

    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise InputError(f"not a readable .pvd collection ({err})", path) from None
    if root.tag != "VTKFile" or root.get("type") != "Collection":
        raise InputError("not a ParaView collection (<VTKFile type=\"Collection\">)", path)
    entries = []
    for node in root.iter("DataSet"):
        try:
            t = float(node.get("timestep", "nan"))
        except ValueError:
            t = float("nan")
        if not np.isfinite(t) or not node.get("file"):
            raise InputError("a <DataSet> lacks a finite timestep or a file", path)
        entries.append((t, path.parent / node.get("file")))
    if not entries:
        raise InputError("the collection lists no data sets", path)
    return sorted(entries, key=lambda e: e[0])


def read_pvd(path: str | os.PathLike) -> MaterialDataset:
    """Frames in time order, concatenated frame-major (original order if recorded)."""
    path = Path(path)
    entries = _pvd_entries(path)
    parts, series = [], False
    for _, file in entries:
        _check_file(file)
        try:
            data = _read_vtk(file)
            series = series or data.GetFieldData().GetArray("frame_times") is not None
            parts.append(_dataset_from_vtk(data))
        except InputError as err:
            raise err.with_path(file) from None
    ds = _concat(parts, np.array([t for t, _ in entries]), path)
    if series or len(parts) > 1:
        return ds
    return dataclasses.replace(ds, frame=None, frame_times=None)  # a static data set


def _concat(parts: list[MaterialDataset], times: np.ndarray, path: Path) -> MaterialDataset:
    first = parts[0]
    for i, p in enumerate(parts[1:], start=1):
        if (p.model, p.param_names) != (first.model, first.param_names):
            raise InputError(f"frame {i} has model {p.model} {list(p.param_names)}, "
                             f"frame 0 has {first.model} {list(first.param_names)}", path)
    if len(set(np.round(times, 12))) != len(times):
        raise InputError("two data sets share a timestep", path)
    offsets = np.cumsum([0] + [p.n_samples for p in parts])
    faces = [p.faces + o for p, o in zip(parts, offsets[:-1], strict=True) if p.faces is not None]
    keys = set.intersection(*(set(p.extras) for p in parts))
    extras = {k: np.concatenate([p.extras[k] for p in parts]) for k in keys}
    order = extras.pop("appedit_order", None)
    ds = MaterialDataset(
        model=first.model, param_names=first.param_names,
        params=np.concatenate([p.params for p in parts]),
        positions=np.concatenate([p.positions for p in parts]),
        frame=np.repeat(np.arange(len(parts)), [p.n_samples for p in parts]),
        frame_times=times, grid_shape=first.grid_shape,
        faces=np.concatenate(faces) if faces else None,
        uv=np.concatenate([p.uv for p in parts]) if all(p.uv is not None for p in parts) else None,
        extras=extras,
    )
    if order is None or sorted(order.tolist()) != list(range(ds.n_samples)):
        return ds
    return _reordered(ds, np.argsort(order, kind="stable"))
