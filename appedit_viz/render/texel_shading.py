"""Texture sets shaded per appearance; the views draw the texels through their units.

A texel's colour is a function of its parameter row, its normal (the
normal map, tangent space = the plane's frame), the light, the view and the
edits. The edits act through the influences, which with the appearance
reduction at alpha = 0 are one value per graph node, and every distinct
parameter row lies in one node. So texels that share a distinct row and a
normal (a *unit*) always share their colour: the view edits and shades the
units (thousands to a few hundred thousand for real 1K-4K sets); the window
draws each texel as its unit's colour on the GPU (``TexelUnits.index_words``,
``render.actors.MaterialActor.show_units``), so a re-shade never touches the
millions of texels. It shades with a distant viewer (the camera's axis), as
material previews do, so directions repeat per normal.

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
import itertools
import time
import weakref
from dataclasses import dataclass, field

import numpy as np

from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.edits import Constraint, EditPlan, parse_edit
from appedit_viz.core.reduction import distinct_rows
from appedit_viz.core.threads import helper_thread, usable_cores
from appedit_viz.render.shading import Shader

try:
    import resource  # a thread's own usage (Unix)
except ImportError:  # pragma: no cover - Windows
    resource = None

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

    def index_words(self) -> np.ndarray:
        """(n,) uint32 per texel: its unit in the low 24 bits (RGB bytes), alpha 255: the
        index texture a view draws the units' colours through (cached; make it in a
        worker, it is one word per texel)."""
        words = getattr(self, "_index_words", None)
        if words is None:
            if self.n_units > 1 << 24:
                raise ValueError("more than 2^24 texel units")
            words = self.unit_of.astype(np.uint32)
            words |= np.uint32(0xFF000000)
            self._index_words = words
        return words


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
        texel_units(ds, doc.propagator.distinct().row_of,
                    ds.frame_samples(doc.frame)).index_words()
        one, first = np.zeros((1, 1)), np.zeros(1, dtype=np.int64)
        rows_differ(one, one)  # the pass's compiled kernels, loaded here, not in a pass
        put_rows(one, first, take_rows(one, first))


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
    influence_reduction: object = None  # the document's node rows are held instead (nodes)
    nodes: dict = field(default_factory=dict)

    @classmethod
    def of(cls, doc) -> ShownEdits:
        constraints = tuple(ShownConstraint(c.cid, copy.deepcopy(c.edits))
                            for c in doc.constraints)
        red = getattr(doc, "influence_reduction", None)
        if red is not None:  # node rows: no per-sample row is scattered for the snapshot
            return cls(bool(doc.show_original), constraints, {}, red,
                       {c.cid: doc.node_influence(c.cid) for c in constraints})
        return cls(bool(doc.show_original), constraints,
                   {c.cid: doc.influence_of(c.cid) for c in constraints})

    def influence_of(self, cid: int) -> np.ndarray | None:
        return self.influences.get(cid)

    def node_influence(self, cid: int) -> np.ndarray | None:
        return self.nodes.get(cid)

    def _row(self, doc, cid: int) -> np.ndarray | None:
        return (doc.influence_of(cid) if self.influence_reduction is None
                else doc.node_influence(cid))

    def shows(self, doc) -> bool:
        """Whether ``doc`` still displays what this snapshot holds (the same influence
        arrays, edits and before/after switch), so colours shaded from it are current."""
        return (self.show_original == bool(doc.show_original)
                and self.constraints == tuple(ShownConstraint(c.cid, c.edits)
                                              for c in doc.constraints)
                and self.influence_reduction is getattr(doc, "influence_reduction", None)
                and all((self.influences if self.influence_reduction is None
                         else self.nodes)[c.cid] is self._row(doc, c.cid)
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
        # units are distinct appearances by construction: never grouped again
        self.shader = Shader(model, np.zeros((units.n_units, 3)), units.normals, intensity,
                             group=False)
        self.revision = 0
        # the (U, P) pair a large pass replaced, which the next large pass writes into
        self._spare: tuple[np.ndarray, np.ndarray] | None = None
        self._handed = False  # a pass holds the spare pair (or began without one)
        self.is_spared = False  # a view asked for a mapped spare pair (``mapped_pair``)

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

    def unit_nodes(self, reduction) -> np.ndarray:
        """(U,) node of ``reduction`` holding each unit's samples (cached per reduction)."""
        kept = getattr(self, "_unit_nodes", None)
        if kept is None or kept[0] is not reduction:
            kept = self._unit_nodes = (reduction, reduction.node_of[self.units.sample])
        return kept[1]

    def units_of_nodes(self, nodes: np.ndarray, reduction) -> np.ndarray:
        """Units whose samples lie in ``nodes`` of ``reduction`` (ascending)."""
        hit = np.zeros(reduction.n_nodes, dtype=bool)
        hit[nodes] = True
        return np.flatnonzero(hit[self.unit_nodes(reduction)])

    def unit_influences(self, doc, units: np.ndarray | None = None) -> np.ndarray | None:
        """(C, k) influences of ``units`` (None: all), read where the document keeps them:
        per node (no per-sample row is touched) or per sample; None if there are none."""
        red = doc.influence_reduction
        if red is not None:
            index = self.unit_nodes(red)
            read = doc.node_influence
        else:
            index = self.units.sample
            read = doc.influence_of
        if units is not None:
            index = index[units]
        u = np.zeros((len(doc.constraints), len(index)))
        found = False
        for i, c in enumerate(doc.constraints):
            row = read(c.cid)
            if row is not None:
                u[i] = row[index]
                found = True
        return u if found else None

    def unit_params(self, doc, units: np.ndarray | None = None) -> np.ndarray:
        """(U, P) parameters as displayed (only ``units`` if given): the edits applied
        with each unit's influence. Rows are edited independently, so a part equals
        the same rows of the whole."""
        base = self.base if units is None else self.base[units]
        # some units' rows are a gathered copy already: edited in place, not copied again
        return self._edited(doc, base, units, None if units is None else base)

    def edit_plan(self, doc) -> EditPlan | None:
        """The plan of ``doc``'s edits, or None where the base is displayed (the original
        shown, or no constraint)."""
        if doc.show_original or not doc.constraints:
            return None
        return EditPlan(self.model, [Constraint(str(c.cid), np.empty(0, dtype=np.int64),
                                                parse_edit(self.model, c.edits))
                                     for c in doc.constraints])

    def _edited(self, doc, base: np.ndarray, units: np.ndarray | None,
                out: np.ndarray | None, plan: EditPlan | None = None,
                planned: bool = False) -> np.ndarray:
        """``base`` (the rows of ``units``, None: all) edited for ``doc``, into ``out``
        (None: a copy); ``base`` itself where nothing is edited. ``planned``: ``plan`` is
        ``edit_plan(doc)`` already (a pass's blocks share one)."""
        if not planned:
            plan = self.edit_plan(doc)
        if plan is None:
            return base
        u = self.unit_influences(doc, units)
        if u is None:
            return base
        return plan.apply(base, u, out=out)

    def update(self, doc, units: np.ndarray | None = None) -> np.ndarray:
        """Re-edit and re-shade: every unit (``units`` None), or only ``units``, the ones
        whose influences may have changed since the last call (a preview's nodes).
        Returns the units whose colour changed; ``unit_rgb`` holds every unit's."""
        kept = getattr(self, "_params", None)
        old = getattr(self, "unit_rgb", None)
        if units is None or kept is None or old is None:
            params = self.unit_params(doc)
            before = None if old is None else old.copy()
            self.unit_rgb = self.shader.colours(params)
            self._params = np.array(params)
            self.revision += 1  # after the writes: a reader that began before them sees it
            if before is None or before.shape != self.unit_rgb.shape:
                return np.arange(self.units.n_units)
            return np.flatnonzero((self.unit_rgb != before).any(axis=1))
        if units.size == 0:
            return units
        kept[units] = self.unit_params(doc, units)
        before = old[units]
        self.unit_rgb = self.shader.colours(kept, candidates=units)
        self.revision += 1
        return units[(self.unit_rgb[units] != before).any(axis=1)]

    @property
    def current(self) -> bool:
        """Whether colours of every unit are kept under the current light and view, so
        that a pass may re-shade only some units (``begin_pass``)."""
        return (getattr(self, "_params", None) is not None
                and getattr(self, "unit_rgb", None) is not None
                and self.shader.shaded_for(self.units.n_units))

    def begin_full(self, shown: ShownEdits) -> FullPass:
        """A re-shade of every unit for ``shown`` under the current light and view, to run
        on any thread (``FullPass.run``) and be kept with ``apply_full``: a light or
        camera move re-shades every unit, too long for the GUI thread on large sets."""
        if shown.influence_reduction is not None:
            self.unit_nodes(shown.influence_reduction)  # cached now, read by the worker
        return FullPass(self, shown, self.revision, self.shader.row_shading())

    def apply_full(self, done: FullPass) -> bool:
        """Keep what ``done`` shaded; False (nothing kept) if this shader changed since it
        began (light, view, another update): its colours are then stale."""
        if done.shader is not self or done.revision != self.revision or done.rgb is None:
            return False
        self.shader.store_all(np.array(done.params), done.rgb)  # params may be ``base``
        self.unit_rgb = self.shader.rgb
        self._params = np.array(done.params)
        self.revision += 1
        return True

    def mapped_pair(self) -> tuple[np.ndarray, np.ndarray]:
        """Two (U, P) float64 arrays with every page written, for ``keep_spare``: make
        them in a worker before the first large pass, which would otherwise fault in
        their pages while a stroke waits for it."""
        pair = (np.empty_like(self.base, dtype=np.float64),
                np.empty_like(self.base, dtype=np.float64))
        for a in pair:
            a.fill(0.0)
        return pair

    def keep_spare(self, pair: tuple[np.ndarray, np.ndarray]) -> bool:
        """Keep ``pair`` (``mapped_pair``) for the next large pass unless one is kept or
        handed to a pass already; whether it was kept."""
        if self._spare is not None or self._handed or pair[0].shape != self.base.shape:
            return False
        self._spare = pair
        return True

    def begin_pass(self, units: np.ndarray, shown: ShownEdits) -> UnitPass:
        """A re-shade of ``units`` for the snapshot ``shown``, to run on any thread
        (``UnitPass.run``) and be applied here with ``apply_pass``. Needs ``current``."""
        if shown.influence_reduction is not None:
            self.unit_nodes(shown.influence_reduction)  # cached now, read by the worker
        spare, self._spare = self._spare, None  # the pass's alone now
        self._handed = True  # a pass gives its pair back (or replaces it) when applied
        return UnitPass(self, np.asarray(units, dtype=np.int64), shown, self.revision,
                        self.shader.row_shading(), self.shader._params, self.unit_rgb.copy(),
                        self._params, spare)

    def apply_pass(self, done: UnitPass) -> np.ndarray | None:
        """Keep what ``done`` shaded; the units whose colour changed, or None if this
        shader changed since the pass began (light, view, a full update): then its
        colours are stale and nothing is kept."""
        if done.shader is self and self._spare is None:
            self._spare = done.spare  # unless replaced below: the pass is done with them
        if done.shader is self:
            self._handed = False
        if done.shader is not self or done.revision != self.revision or done.changed is None:
            return None
        if done.displayed is not None:  # a large pass: its arrays replace these whole
            # the replaced pair is written by the next large pass, not allocated afresh:
            # no reader is left (one pass at a time; a split reading them is then stale)
            self._spare = (self._params, self.shader._params)
            self._params = done.displayed
            self.shader.store_all(done.shaded, done.table)
            self.unit_rgb = self.shader.rgb
            self.revision += 1
            return done.changed
        # a small pass (fewer than 1 / REPLACED_SHARE of the units): rows, never all
        moved = done.moved
        self._params[done.units] = done.params
        rgb = done.table[moved]
        self.shader.store_rows(moved, done.params[done.differs], rgb)
        if self.unit_rgb is not self.shader.rgb:
            self.unit_rgb[moved] = rgb
        self.revision += 1
        return done.changed

    def split(self, units: TexelUnits) -> TexelShader:
        """A shader of ``units`` refined from this one's (``units.parent``), starting from
        this one's colours: a new graph's split shades only the units whose displayed
        parameters then differ, not every unit again."""
        child = TexelShader.__new__(TexelShader)
        child.model, child.units, child.revision = self.model, units, 0
        child._spare = None  # its arrays are its own size: the parent's spare does not fit
        child._handed = child.is_spared = False
        child.base = self.base[units.parent]
        child.shader = self.shader.gathered(units.parent)
        if hasattr(self, "unit_rgb"):
            child.unit_rgb = self.unit_rgb[units.parent]
        return child

    def colours(self, doc) -> np.ndarray:
        """(n, 3) sRGB uint8 of the displayed texels (a view of 4-byte texels)."""
        self.update(doc)
        return self.texel_rgb()

    def texel_rgb(self) -> np.ndarray:
        """A new (n, 3) array of the last colours: cheaper than copying the last result."""
        return gather_rgb(self.unit_rgb, self.units.unit_of)


class FullPass:
    """Every unit re-edited and re-shaded from snapshots (``TexelShader.begin_full``),
    for a worker: it reads the shader's fixed arrays and the snapshot only."""

    def __init__(self, shader: TexelShader, shown: ShownEdits, revision: int, shading):
        self.shader, self.shown, self.revision, self._shading = shader, shown, revision, shading
        self.params: np.ndarray | None = None  # (U, P) displayed parameters
        self.rgb: np.ndarray | None = None  # (U, 3) their colours

    def run(self) -> FullPass:
        self.params = self.shader.unit_params(self.shown)
        self.rgb = self._shading.srgb(slice(None), self.params)
        return self


# A pass over at least 1/REPLACED_SHARE of the units builds whole new parameter arrays
# in its worker, in blocks of PASS_BLOCK_UNITS units on two threads; smaller ones are
# written into the kept arrays row by row.
REPLACED_SHARE = 4
PASS_BLOCK_UNITS = 8192
HELPED_BLOCKS = 3  # a pass of at least this many blocks shares them with a helper thread


def _fitting(spare: np.ndarray | None, like: np.ndarray) -> np.ndarray:
    """``spare`` if it has ``like``'s shape and type (its pages already mapped), else a
    new array."""
    if spare is None or spare.shape != like.shape or spare.dtype != like.dtype:
        return np.empty_like(like)
    return spare


class UnitPass:
    """One re-shade of some units (and, if asked, the gather of every texel from the
    result: a view drawing through the units needs none), made from snapshots
    (``TexelShader.begin_pass``) so that it may run in a worker: it reads the shader's
    fixed arrays and the snapshot only, and writes its own."""

    def __init__(self, shader: TexelShader, units: np.ndarray, shown: ShownEdits,
                 revision: int, shading, kept: np.ndarray, table: np.ndarray,
                 displayed: np.ndarray, spare: tuple[np.ndarray, np.ndarray] | None = None):
        self.shader, self.units, self.shown, self.revision = shader, units, shown, revision
        self._shading, self._kept, self._displayed = shading, kept, displayed
        # two (U, P) buffers no one else reads, for ``displayed`` and ``shaded``: fresh
        # arrays of this size are mapped page by page, which costs more than the pass
        self.spare = spare
        self.table = table  # (U, 3) every unit's colour, this pass's units updated by ``run``
        # A large pass's replacements of the shader's displayed and shaded (U, P)
        # parameters, built here so that keeping them costs the GUI thread no row writes.
        self.displayed: np.ndarray | None = None
        self.shaded: np.ndarray | None = None
        self.params: np.ndarray | None = None  # (k, P) displayed parameters of ``units``
        self.differs: np.ndarray | None = None  # (k,) whose parameters changed
        self.moved: np.ndarray | None = None  # those units
        self.changed: np.ndarray | None = None  # units whose colour changed
        self.words: np.ndarray | None = None  # the texels gathered, when asked for
        self.written = 0  # texels ``run`` wrote into the buffer
        self.stages: dict[str, float] = {}  # perf_counter seconds of each stage of ``run``
        self.created = time.perf_counter()  # begun on the GUI thread (``run`` may wait)

    def run(self, out: np.ndarray | None = None, gather: bool = False) -> UnitPass:
        """Re-edit and re-shade the units whose parameters changed, then, if a colour
        changed or ``gather`` asks for it, gather every texel from the colours into
        ``out`` (the texture's (n,) RGBA words; ``words`` is left None otherwise)."""
        clock = _StageClock()
        self._run_some(clock)
        if out is not None and (gather or self.changed.size):
            np.take(rgba_words(self.table), self.shader.units.unit_of, out=out)
            self.words, self.written = out, len(out)
        clock.mark("gather")
        self.stages = clock.stages
        return self

    def _run_some(self, clock: _StageClock) -> None:
        """The queued units edited; those whose parameters differ re-shaded."""
        units = self.units
        if units.size * REPLACED_SHARE >= self.shader.units.n_units and units.size:
            self._run_blocks(clock)
            return
        # fewer than 1 / REPLACED_SHARE of the units here: rows, never all of them
        self.params = params = self.shader.unit_params(self.shown, units)
        clock.mark("edit")
        self.differs = (params != self._kept[units]).any(axis=1)
        if self.differs.all():
            self.moved, moved, fresh = units, units, params
        else:
            self.moved = moved = units[self.differs]
            fresh = params[self.differs]
        before = self.table[moved].copy()
        clock.mark("compare")
        if len(self.moved):
            self.table[moved] = self._shading.srgb(moved, fresh)
        self.changed = self.moved[(self.table[moved] != before).any(axis=1)]
        clock.mark("shade")

    def _run_blocks(self, clock: _StageClock) -> None:
        """A large pass: the shader's new displayed and shaded arrays built whole, in
        blocks of PASS_BLOCK_UNITS consecutive units, taken by two threads at once from
        HELPED_BLOCKS blocks on (the worker's and a helper). Each block copies its rows
        of the kept arrays, edits its queued units, re-shades those whose parameters
        differ and writes them: its temporaries stay in cache and are reused, and the
        solve waits for this pass's frame, so both cores are free. Rows are edited and
        shaded independently: the result equals one pass over all the units."""
        n = self.shader.units.n_units
        into = self.spare or (None, None)
        self.displayed = _fitting(into[0], self._displayed)
        self.shaded = _fitting(into[1], self._kept)
        plan = self.shader.edit_plan(self.shown)
        starts = np.arange(0, n + PASS_BLOCK_UNITS, PASS_BLOCK_UNITS).clip(max=n)
        bounds = np.searchsorted(self.units, starts)  # each block's queued units
        n_blocks = len(starts) - 1
        done: list[tuple[np.ndarray, np.ndarray] | None] = [None] * n_blocks
        taken = itertools.count()  # next() is atomic under the GIL: blocks go to who is free

        def work() -> dict[str, float]:
            spans = dict.fromkeys(("edit", "compare", "shade", "arrays"), 0.0)
            cpu, system, faults = _thread_usage()
            while (b := next(taken)) < n_blocks:
                done[b] = self._block(int(starts[b]), int(starts[b + 1]),
                                      self.units[bounds[b]:bounds[b + 1]], plan, spans)
            after = _thread_usage()
            spans.update(cpu=after[0] - cpu, system=after[1] - system,
                         faults=after[2] - faults)
            return spans

        # a shader of few blocks (a small set's) is not split: the helper would cost more
        helper = (helper_thread("texel-pass").submit(work)
                  if n_blocks >= HELPED_BLOCKS and usable_cores() > 1 else None)
        try:
            spans = work()
        finally:
            theirs = helper.result() if helper is not None else {}
        differs = np.concatenate([d for d, _ in done])
        self.differs = differs
        self.moved = self.units[differs]
        self.changed = np.concatenate([c for _, c in done])
        self.params = None  # in ``displayed``: a large pass is kept whole
        clock.helped(tuple(theirs.get(key, 0) for key in ("cpu", "system", "faults")))
        clock.mark("blocks")
        for key in ("edit", "compare", "shade", "arrays"):  # summed over both threads
            clock.stages[key] = spans[key] + theirs.get(key, 0.0)
        clock.stages["threads"] = 1 + (helper is not None)

    def _block(self, lo: int, hi: int, queued: np.ndarray, plan: EditPlan | None,
               spans: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """Units ``lo:hi`` of a large pass (``queued`` of them re-edited): (whether each
        queued unit's parameters differ, the units whose colour changed)."""
        t0 = time.perf_counter()
        whole = queued.size == hi - lo  # every row is written below: nothing to copy
        if not whole:
            self.displayed[lo:hi] = self._displayed[lo:hi]
            self.shaded[lo:hi] = self._kept[lo:hi]
        if queued.size == 0:
            spans["arrays"] += time.perf_counter() - t0
            return np.zeros(0, dtype=bool), queued
        rows = take_rows(self.shader.base, queued)
        params = self.shader._edited(self.shown, rows, queued, rows, plan, planned=True)
        t1 = time.perf_counter()
        kept = self._kept[lo:hi] if whole else take_rows(self._kept, queued)
        differs = rows_differ(params, kept)
        every = bool(differs.all())
        moved = queued if every else queued[differs]
        fresh = params if every else params[differs]
        t2 = time.perf_counter()
        if moved.size:
            rgb = self._shading.srgb(moved, fresh)
            changed = moved[(rgb != self.table[moved]).any(axis=1)]
            self.table[moved] = rgb
        else:
            changed = moved
        t3 = time.perf_counter()
        if whole:
            self.displayed[lo:hi] = params
            if every:
                self.shaded[lo:hi] = params
            else:
                kept = kept.copy()
                kept[differs] = fresh
                self.shaded[lo:hi] = kept
        else:
            put_rows(self.displayed, queued, params)
            put_rows(self.shaded, moved, fresh)
        t4 = time.perf_counter()
        spans["edit"] += t1 - t0
        spans["compare"] += t2 - t1
        spans["shade"] += t3 - t2
        spans["arrays"] += t4 - t3
        return differs, changed

    def released(self) -> UnitPass:
        """This pass without its row arrays (kept by the shader or garbage now): what a
        log of passes may hold without holding their memory."""
        self.params = self.differs = self.moved = self.table = None
        self.displayed = self.shaded = self._kept = self._displayed = self.spare = None
        self.shown = None
        return self


class _StageClock:
    """Wall seconds of consecutive stages, and of the whole: when it started and the
    CPU seconds of the calling thread and of the helpers it reported (``helped``), so
    that a pass's traces tell waiting from working."""

    def __init__(self):
        self.started = self._last = time.perf_counter()
        self._usage = _thread_usage()
        self._last_faults = self._usage[2]
        self._helpers = (0.0, 0.0, 0)  # usage of helper threads reported so far
        self.stages: dict[str, float] = {}

    def helped(self, usage: tuple[float, float, int]) -> None:
        """Add a helper thread's (CPU s, of it in the kernel s, page faults)."""
        self._helpers = tuple(a + b for a, b in zip(self._helpers, usage, strict=True))

    def mark(self, name: str) -> None:
        now = time.perf_counter()
        self.stages[name] = now - self._last
        usage = tuple(a + b for a, b in zip(_thread_usage(), self._helpers, strict=True))
        self.stages["cpu"] = usage[0] - self._usage[0]
        self.stages["system"] = usage[1] - self._usage[1]
        self.stages["faults"] = usage[2] - self._usage[2]
        self.stages[f"{name} faults"] = usage[2] - self._last_faults
        self._last_faults = usage[2]
        self.stages["started"] = self.started
        self._last = now


def _thread_usage() -> tuple[float, float, int]:
    """(CPU s, of it in the kernel s, page faults) of the calling thread so far."""
    who = getattr(resource, "RUSAGE_THREAD", None)
    if who is None:  # not Linux: the CPU only
        return time.thread_time(), 0.0, 0
    u = resource.getrusage(who)
    return u.ru_utime + u.ru_stime, u.ru_stime, u.ru_minflt + u.ru_majflt


class UnitColours:
    """Per-texel colours read through their units' colours: ``[rows]`` gathers only
    those rows (what a stroke's re-tint needs), never the whole texture."""

    def __init__(self, unit_rgb: np.ndarray, unit_of: np.ndarray):
        self.unit_rgb, self.unit_of = unit_rgb, unit_of

    def __getitem__(self, rows) -> np.ndarray:
        return self.unit_rgb[self.unit_of[rows]]

    def __len__(self) -> int:
        return len(self.unit_of)


def rgba_words(rgb: np.ndarray) -> np.ndarray:
    """(k,) uint32 RGBA words (alpha 255) of (k, 3) uint8 colours: the unit of a gather."""
    packed = np.full((len(rgb), 4), 255, dtype=np.uint8)
    packed[:, :3] = rgb
    return packed.view(np.uint32).ravel()


def split_shader(parent: TexelShader, node_of: np.ndarray, samples: np.ndarray,
                 shown: ShownEdits | None) -> TexelShader:
    """``parent`` split so that no unit spans two graph nodes (``node_of``: the node of
    every sample) and shaded for ``shown``: a new graph's whole re-shade, for a worker
    (it only reads ``parent``; compare its ``revision`` before and after)."""
    child = parent.split(refine_units(parent.units, node_of[samples], samples))
    child.units.index_words()  # the view's index texture, made here rather than at its swap
    if shown is not None:
        child.colours(shown)
    return child


def rows_differ(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(k,) bool: ``(a != b).any(axis=1)`` for two (k, P) float64 arrays, compiled and
    without the GIL (a pass's two threads compare at once, with no (k, P) temporary)."""
    from appedit_viz.render._pass_jit import rows_differ as kernel

    out = np.empty(len(a), dtype=np.bool_)
    if a.dtype == b.dtype == np.float64 and a.shape == b.shape:
        kernel(a, b, out)
    else:
        np.any(a != b, axis=1, out=out)
    return out


def take_rows(a: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``a[index]`` (a new array) for a C-contiguous (n, P) float64 ``a``, compiled and
    without the GIL; numpy's gather otherwise."""
    if not (a.dtype == np.float64 and a.ndim == 2 and a.flags.c_contiguous):
        return a[index]
    from appedit_viz.render._pass_jit import take_rows as kernel

    out = np.empty((len(index), a.shape[1]))
    kernel(a, np.asarray(index, dtype=np.int64), out)
    return out


def put_rows(a: np.ndarray, index: np.ndarray, values: np.ndarray) -> None:
    """``a[index] = values`` (``index`` without repeats), compiled and without the GIL
    for (n, P) float64 arrays of one shape; numpy's scatter otherwise."""
    if not (a.dtype == values.dtype == np.float64 and a.ndim == values.ndim == 2
            and a.shape[1] == values.shape[1] and len(index) == len(values)):
        a[index] = values
        return
    from appedit_viz.render._pass_jit import put_rows as kernel

    kernel(a, np.asarray(index, dtype=np.int64), values)


def gather_rgb(rgb: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``rgb[index]`` for (k, 3) uint8 colours, as one 4-byte gather per texel (a
    3-byte row gather is several times slower); returns an (n, 3) view."""
    packed = np.zeros((len(rgb), 4), dtype=np.uint8)
    packed[:, :3] = rgb
    out = np.take(packed.view(np.uint32).ravel(), index)
    return out.view(np.uint8).reshape(-1, 4)[:, :3]
