"""Texture sets shaded per appearance, then scattered to their texels.

A texel's colour is a function of its parameter row, its normal (the
normal map, tangent space = the plane's frame), the light, the view and the
edits. The edits act through the influences, which with the appearance
reduction at alpha = 0 are one value per graph node, and every distinct
parameter row lies in one node. So texels that share a distinct row and a
normal (a *unit*) always share their colour: the view edits and shades the
units (thousands to a few hundred thousand for real 1K-4K sets) and gathers
the colours to the millions of texels. It shades with a distant viewer (the
camera's axis), as material previews do, so directions repeat per normal.

Units are found once per dataset and frame (``texel_units``: the distinct
rows come from the propagator's cache, which the graph job reuses) and may be
prepared off the GUI thread right after a file is read (``prepare_texels``).
A new graph with alpha > 0 splits them by node, and ``split_shader`` makes the
split shader with its first colours in a worker, from a ``ShownEdits``
snapshot of the document (``TexelShader.revision`` tells whether the parent
changed meanwhile, so that a stale split is thrown away).
"""

from __future__ import annotations

import copy
import weakref
from dataclasses import dataclass, field

import numpy as np

from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.edits import Constraint, EditPlan, parse_edit
from appedit_viz.core.reduction import distinct_rows
from appedit_viz.render.shading import Shader

DENSE_KEYS_PER_TEXEL = 4  # combine (row, normal) keys through a table up to this size


@dataclass
class TexelUnits:
    """Displayed texels grouped by (distinct parameter row, normal)."""

    unit_of: np.ndarray  # (n,) unit of every displayed texel
    sample: np.ndarray  # (U,) dataset index of one member of each unit (members are alike)
    normals: np.ndarray  # (U, 3) unit normal of each unit
    parent: np.ndarray | None = None  # (U,) the unit each was split from (refine_units)

    @property
    def n_units(self) -> int:
        return len(self.sample)


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def texel_units(dataset: MaterialDataset, row_of: np.ndarray, samples: np.ndarray
                ) -> TexelUnits:
    """Units of the displayed ``samples`` given every sample's distinct row ``row_of``
    (cached per dataset and displayed set)."""
    per_dataset = _CACHE.setdefault(dataset, {})
    key = (samples.size, int(samples[0]) if samples.size else 0)
    if key not in per_dataset:
        per_dataset[key] = _units(dataset, row_of, samples)
    return per_dataset[key]


def _units(dataset: MaterialDataset, row_of: np.ndarray, samples: np.ndarray) -> TexelUnits:
    rows = row_of[samples]
    normals = dataset.extras.get("normals")
    if normals is None or np.shape(normals) != (dataset.n_samples, 3):
        normal_of = np.zeros(len(samples), dtype=np.int64)
        table = np.array([[0.0, 0.0, 1.0]])
    else:
        shown = np.asarray(normals, dtype=np.float64)[samples]
        groups = distinct_rows(shown)
        normal_of, table = groups.row_of, unit_vectors(shown[groups.first])
    unit_of, member = _group_keys(rows.astype(np.int64) * len(table) + normal_of)
    return TexelUnits(unit_of=unit_of, sample=samples[member],
                      normals=table[normal_of[member]])


def refine_units(units: TexelUnits, node_of: np.ndarray, samples: np.ndarray) -> TexelUnits:
    """Units split so that none spans two graph nodes (``node_of`` per displayed texel,
    ``samples`` the texels' dataset indices): needed when nodes split distinct rows
    (alpha > 0). Each unit's ``sample`` is one of its own members, so the influence
    read there is its node's."""
    n_nodes = int(node_of.max()) + 1 if node_of.size else 1
    unit_of, member = _group_keys(units.unit_of.astype(np.int64) * n_nodes + node_of)
    old = units.unit_of[member]
    return TexelUnits(unit_of=unit_of, sample=samples[member], normals=units.normals[old],
                      parent=old)


def _group_keys(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(group of every key, numbered 0..G-1; one member of each group)."""
    span = int(key.max()) + 1 if key.size else 1
    if span <= DENSE_KEYS_PER_TEXEL * max(len(key), 1):  # a table lookup, no sort of n keys
        present = np.zeros(span, dtype=bool)
        present[key] = True
        number = np.cumsum(present) - 1
        group = number[key]
        n_groups = int(number[-1]) + 1 if key.size else 0
    else:
        _, group = np.unique(key, return_inverse=True)
        group = group.ravel()
        n_groups = int(group.max()) + 1
    member = np.empty(n_groups, dtype=np.int64)
    member[group] = np.arange(len(key))  # any member will do: members are alike
    return group, member


def unit_vectors(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.where(n > 0, v / np.maximum(n, 1e-300), [0.0, 0.0, 1.0])


def prepare_texels(doc) -> None:
    """Find the distinct rows and the texel units of a freshly read document (call it in
    the worker that read the file, so the window binds the document at once)."""
    ds = doc.dataset
    if ds.grid_shape is not None and doc.propagator.reduced:
        texel_units(ds, doc.propagator.distinct().row_of, ds.frame_samples(doc.frame))


def uses_texel_units(doc, kind: str) -> bool:
    """Whether a view of ``doc`` may shade per unit: a texture whose influences are one
    value per graph node (the appearance reduction)."""
    return kind == "grid" and doc.model.interactive and doc.propagator.reduced


@dataclass(frozen=True)
class ShownConstraint:
    cid: int
    edits: dict


@dataclass(frozen=True)
class ShownEdits:
    """What ``TexelShader.unit_params`` reads of a document, captured on the GUI thread so
    that a worker may shade from it while the document moves on: the document replaces
    its influence rows and never writes them in place, so holding them is a snapshot."""

    show_original: bool
    constraints: tuple[ShownConstraint, ...]
    influences: dict = field(default_factory=dict)

    @classmethod
    def of(cls, doc) -> ShownEdits:
        constraints = tuple(ShownConstraint(c.cid, copy.deepcopy(c.edits))
                            for c in doc.constraints)
        return cls(bool(doc.show_original), constraints,
                   {c.cid: doc.influence_of(c.cid) for c in constraints})

    def influence_of(self, cid: int) -> np.ndarray | None:
        return self.influences.get(cid)

    def shows(self, doc) -> bool:
        """Whether ``doc`` still displays what this snapshot holds (the same influence
        arrays, edits and before/after switch), so colours shaded from it are current."""
        return (self.show_original == bool(doc.show_original)
                and self.constraints == tuple(ShownConstraint(c.cid, c.edits)
                                              for c in doc.constraints)
                and all(self.influences[c.cid] is doc.influence_of(c.cid)
                        for c in self.constraints))


class TexelShader:
    """Colours of a texture's displayed texels, one BRDF evaluation per changed unit.

    ``revision`` moves on after every change of its state (light, view, colours):
    a worker reading it (``split_shader``) got a consistent state if the revision
    is the same once it is done.
    """

    def __init__(self, model: BRDFModel, params: np.ndarray, units: TexelUnits,
                 intensity: float):
        self.model = model
        self.units = units
        self.base = np.ascontiguousarray(params[units.sample])  # (U, P) unedited
        self.shader = Shader(model, np.zeros((units.n_units, 3)), units.normals, intensity)
        self.revision = 0

    @property
    def last_evaluated(self) -> int:
        return self.shader.last_evaluated

    def set_light(self, direction: np.ndarray) -> None:
        self.shader.set_light(direction)
        self.revision += 1

    def set_view_direction(self, towards_viewer: np.ndarray) -> None:
        """The distant viewer: every texel sees the camera along ``towards_viewer``."""
        d = np.asarray(towards_viewer, dtype=np.float64)
        self.shader.set_eye(d / np.linalg.norm(d))  # unit positions are the origin
        self.revision += 1

    def unit_params(self, doc) -> np.ndarray:
        """(U, P) parameters as displayed: the edits applied with each unit's influence."""
        if doc.show_original or not doc.constraints:
            return self.base
        u = np.zeros((len(doc.constraints), self.units.n_units))
        found = False
        for i, c in enumerate(doc.constraints):
            row = doc.influence_of(c.cid)
            if row is not None:
                u[i] = row[self.units.sample]
                found = True
        if not found:
            return self.base
        plan = EditPlan(self.model, [Constraint(str(c.cid), np.empty(0, dtype=np.int64),
                                                parse_edit(self.model, c.edits))
                                     for c in doc.constraints])
        return plan.apply(self.base, u)

    def split(self, units: TexelUnits) -> TexelShader:
        """A shader of ``units`` refined from this one's (``units.parent``), starting from
        this one's colours: a new graph's split shades only the units whose displayed
        parameters then differ, not every unit again."""
        child = TexelShader.__new__(TexelShader)
        child.model, child.units, child.revision = self.model, units, 0
        child.base = self.base[units.parent]
        child.shader = self.shader.gathered(units.parent)
        if hasattr(self, "unit_rgb"):
            child.unit_rgb = self.unit_rgb[units.parent]
        return child

    def colours(self, doc) -> np.ndarray:
        """(n, 3) sRGB uint8 of the displayed texels (a view of 4-byte texels)."""
        self.unit_rgb = self.shader.colours(self.unit_params(doc))
        self.revision += 1  # after the writes: a reader that began before them sees it
        return self.texel_rgb()

    def texel_rgb(self) -> np.ndarray:
        """A new (n, 3) array of the last colours: cheaper than copying the last result."""
        return gather_rgb(self.unit_rgb, self.units.unit_of)


def split_shader(parent: TexelShader, node_of: np.ndarray, samples: np.ndarray,
                 shown: ShownEdits | None) -> TexelShader:
    """``parent`` split so that no unit spans two graph nodes (``node_of``: the node of
    every sample) and shaded for ``shown``: a new graph's whole re-shade, for a worker
    (it only reads ``parent``; compare its ``revision`` before and after)."""
    child = parent.split(refine_units(parent.units, node_of[samples], samples))
    if shown is not None:
        child.colours(shown)
    return child


def gather_rgb(rgb: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``rgb[index]`` for (k, 3) uint8 colours, as one 4-byte gather per texel (a
    3-byte row gather is several times slower); returns an (n, 3) view."""
    packed = np.zeros((len(rgb), 4), dtype=np.uint8)
    packed[:, :3] = rgb
    out = np.take(packed.view(np.uint32).ravel(), index)
    return out.view(np.uint8).reshape(-1, 4)[:, :3]
