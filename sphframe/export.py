"""ParaView/VisIt view of a history: an XDMF 3 file whose data items point into the
netCDF4 (HDF5) file, so the particle time series opens without copying any data.

Each record is a grid of ``Polyvertex`` points; positions are a hyperslab of
``/position`` (time, particle, spatial); scalar fields a hyperslab of their variable;
2-vectors are exposed as their ``_x`` and ``_y`` components (XDMF vectors are 3D);
``phase`` is attached to every record.
"""

from __future__ import annotations

import os
from xml.sax.saxutils import quoteattr


def _slab(path, var, shape, k, comp=None):
    t, n = shape[0], shape[1]
    if len(shape) == 2:
        sel = f"{k} 0 1 1 1 {n}"
        dims, inner = f"{n}", f"{t} {n}"
        count_dims = "3 2"
    else:
        c0, cn = (0, shape[2]) if comp is None else (comp, 1)
        sel = f"{k} 0 {c0} 1 1 1 1 {n} {cn}"
        dims = f"{n} {cn}" if comp is None else f"{n}"
        inner = f"{t} {n} {shape[2]}"
        count_dims = "3 3"
    return (f'<DataItem ItemType="HyperSlab" Dimensions="{dims}" Type="HyperSlab">'
            f'<DataItem Dimensions="{count_dims}" Format="XML">{sel}</DataItem>'
            f'<DataItem Dimensions="{inner}" NumberType="Float" Precision="8" Format="HDF">'
            f'{path}:/{var}</DataItem></DataItem>')


def write_xdmf(history, out=None) -> str:
    """Write ``out`` (default: the history's name with ``.xdmf``) and return its path."""
    from .history import open_history

    history = os.fspath(history)
    ds = open_history(history)
    try:
        times = ds.time.values
        n = ds.sizes["particle"]
        fields = [v for v in ds.data_vars
                  if ds[v].dims[:2] == ("time", "particle") and v != "position"]
        shapes = {v: ds[v].shape for v in fields + ["position"]}
    finally:
        ds.close()
    out = out or os.path.splitext(history)[0] + ".xdmf"
    ref = os.path.relpath(os.path.abspath(history), os.path.dirname(os.path.abspath(out)))
    lines = ['<?xml version="1.0" ?>', '<Xdmf Version="3.0">', "<Domain>",
             '<Grid Name="particles" GridType="Collection" CollectionType="Temporal">']
    for k, t in enumerate(times):
        lines.append(f'<Grid Name="record{k}" GridType="Uniform">')
        lines.append(f'<Time Value="{float(t)!r}"/>')
        lines.append(f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}" '
                     f'NodesPerElement="1"/>')
        lines.append('<Geometry GeometryType="XY">'
                     + _slab(ref, "position", shapes["position"], k) + "</Geometry>")
        lines.append('<Attribute Name="phase" AttributeType="Scalar" Center="Node">'
                     f'<DataItem Dimensions="{n}" NumberType="Int" Precision="4" Format="HDF">'
                     f"{ref}:/phase</DataItem></Attribute>")
        for v in fields:
            shape = shapes[v]
            comps = [None] if len(shape) == 2 else [0, 1]
            for c in comps:
                name = v if c is None else f"{v}_{'xy'[c]}"
                lines.append(f"<Attribute Name={quoteattr(name)} AttributeType=\"Scalar\" "
                             f'Center="Node">' + _slab(ref, v, shape, k, c) + "</Attribute>")
        lines.append("</Grid>")
    lines += ["</Grid>", "</Domain>", "</Xdmf>"]
    with open(out, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return out
