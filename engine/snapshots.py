"""Particle snapshots for ParaView: one HDF5 file and an XDMF index of it.

`DIR/snapshots.h5` has a group per snapshot, `/snapshot_000012/`, holding
`position` (n, 3) m (2D sections have y = 0), `velocity` (n, 3) m/s, `pressure` Pa,
`density` kg/m3 (the particle's own density times its normalised kernel sum; wall
particles, whose pairs with other walls are not searched, show their own density),
`kind` (0 fluid, 1 wall, 2 body) and `body` (the body's index, -1 for others), with
the time in its attributes. `DIR/snapshots.xdmf` is rewritten after each snapshot:
a temporal collection of Polyvertex grids (XDMF 3) pointing at those datasets, so
ParaView opens the whole series as one time-varying dataset.

Each snapshot opens, appends to and closes the file, so a run that stops keeps all
complete snapshots; on resume, snapshots written after the checkpoint are dropped.
"""

from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import h5py
import numpy as np

from .geometry import BODY
from .state import ParticleState

H5_NAME = "snapshots.h5"
XDMF_NAME = "snapshots.xdmf"
FIELDS = {
    "velocity": ("Vector", "m/s"),
    "pressure": ("Scalar", "Pa"),
    "density": ("Scalar", "kg/m3"),
    "kind": ("Scalar", "1"),
    "body": ("Scalar", "1"),
}


def _xyz(values: np.ndarray) -> np.ndarray:
    """(n, 2) x-z section values as (n, 3) with y = 0; (n, 3) unchanged."""
    if values.shape[1] == 3:
        return values
    out = np.zeros((values.shape[0], 3))
    out[:, 0], out[:, 2] = values[:, 0], values[:, 1]
    return out


def snapshot_arrays(state: ParticleState) -> dict[str, np.ndarray]:
    """The fields of one snapshot; `pressure` is the water's (ParticleState.water_pressure)."""
    body = np.where(state.kind == BODY, state.group, -1).astype(np.int32)
    return {
        "position": _xyz(state.x),
        "velocity": _xyz(state.u),
        "pressure": state.water_pressure.astype(float),
        "density": state.mass / state.volume * state.sigma,
        "kind": state.kind.astype(np.int32),
        "body": body,
    }


class SnapshotWriter:
    def __init__(self, directory: str | Path, keep: int | None = None) -> None:
        """Snapshots in `directory`; `keep` (on resume) drops those from that index on."""
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.h5_path = self.directory / H5_NAME
        self.grids: list[str] = []  # the XDMF grid of every snapshot written, in order
        if keep is None:
            self.h5_path.unlink(missing_ok=True)
            self.count = 0
        else:
            self.count = keep
            if self.h5_path.exists():
                with h5py.File(self.h5_path, "a") as f:
                    for name in sorted(f):
                        if int(name.rsplit("_", 1)[-1]) >= keep:
                            del f[name]
                        else:
                            group = f[name]
                            self.grids.append(
                                _grid(name, float(group.attrs["time"]), group["position"].shape[0])
                            )
        self._write_xdmf()

    @staticmethod
    def group_name(index: int) -> str:
        return f"snapshot_{index:06d}"

    def write(self, state: ParticleState) -> None:
        arrays = snapshot_arrays(state)
        name = self.group_name(self.count)
        with h5py.File(self.h5_path, "a") as f:
            group = f.create_group(name)
            group.attrs.update({"time": state.t, "step": state.step})
            for field, values in arrays.items():
                group.create_dataset(field, data=values, compression="gzip", compression_opts=1)
        self.grids.append(_grid(name, state.t, state.n))
        self.count += 1
        self._write_xdmf()

    def _write_xdmf(self) -> None:
        """The index of every snapshot so far (kept in memory: the HDF5 file is not reread)."""
        text = (
            '<?xml version="1.0" ?>\n<Xdmf Version="3.0">\n <Domain>\n'
            '  <Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n'
            + "".join(self.grids)
            + "  </Grid>\n </Domain>\n</Xdmf>\n"
        )
        partial = self.directory / (XDMF_NAME + ".partial")
        partial.write_text(text)
        os.replace(partial, self.directory / XDMF_NAME)


def _item(name: str, path: str, n: int, components: int, number: str) -> str:
    dims = f"{n} {components}" if components > 1 else f"{n}"
    precision = 8 if number == "Float" else 4
    return (
        f'     <DataItem Dimensions="{dims}" NumberType="{number}" Precision="{precision}" Format="HDF">'
        f"{H5_NAME}:/{path}</DataItem>\n"
    )


def _grid(name: str, time: float, n: int) -> str:
    parts = [
        f'   <Grid Name={quoteattr(name)} GridType="Uniform">\n',
        f'    <Time Value="{time!r}"/>\n',
        f'    <Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"/>\n',
        '    <Geometry GeometryType="XYZ">\n',
        _item(name, f"{name}/position", n, 3, "Float"),
        "    </Geometry>\n",
    ]
    for field, (kind, _units) in FIELDS.items():
        number = "Int" if field in ("kind", "body") else "Float"
        parts.append(f'    <Attribute Name="{field}" AttributeType="{kind}" Center="Node">\n')
        parts.append(_item(name, f"{name}/{field}", n, 3 if kind == "Vector" else 1, number))
        parts.append("    </Attribute>\n")
    parts.append("   </Grid>\n")
    return "".join(parts)
