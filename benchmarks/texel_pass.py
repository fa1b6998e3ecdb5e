"""GUI-thread work of a texture preview pass: re-shading on the GUI thread vs in a worker.

Run::

    .venv/bin/python benchmarks/texel_pass.py --sizes 256 490 --repeats 5

A preview that moves every node's influence (the first preview of a stroke
whose constraint spreads over the whole texture) re-shades every texel unit
and gathers every texel. The in-process baseline does it as the model view
did before: ``TexelShader.update`` of the units and the gather on the GUI
thread. The new way splits it: ``begin_pass`` and ``apply_pass`` on the GUI
thread, ``UnitPass.run`` (edit, shade, gather into the spare buffer) in a
worker. It prints, per size, the medians of the GUI thread's CPU seconds and
of the whole pass's, and their ratio. The patches demo (noisy parameters) has
one unit per texel, so ``--size 490`` is the 240k window demo's pass; the
influences are per sample (no graph is built), which is the same work per unit.
The last columns compare the worker's pass with the model's fused shading
(``WardModel.srgb8_rows``) and with numpy's (``numpy_shading``), alternating.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script: the repository root holds ``benchmarks``
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.gui import COLOUR_EDIT, speed_gauge  # noqa: E402


def setup(size: int):
    from appedit_builtins.brdf.ward import WardModel
    from appedit_builtins.demos.patches import make_patches
    from appedit_viz.core.reduction import distinct_rows
    from appedit_viz.model.document import Document
    from appedit_viz.render.texel_shading import TexelShader, texel_units

    ds = make_patches(size=size, seed=3, count=12)
    doc = Document(ds, WardModel())
    cids = [doc.add_constraint(str(i), edits=COLOUR_EDIT if i == 2 else None).cid
            for i in range(3)]
    samples = np.arange(ds.n_samples)
    units = texel_units(ds, distinct_rows(ds.params).row_of, samples)
    shader = TexelShader(doc.model, ds.params, units, doc.light_intensity)
    shader.set_light(doc.light)
    shader.set_view_direction(np.array([0.0, 0.0, 1.0]))
    return doc, cids, shader


def new_influences(doc, cids, rng) -> None:
    values = rng.random((len(cids), doc.n_samples))
    doc.set_influence(cids, values / values.sum(axis=0), final=False)


def old_way(doc, shader, words) -> float:
    """GUI-thread CPU seconds: the units re-shaded and every texel gathered there."""
    from appedit_viz.render.texel_shading import rgba_words

    c0 = time.thread_time()
    shader.update(doc, np.arange(shader.units.n_units))
    np.take(rgba_words(shader.unit_rgb), shader.units.unit_of, out=words)
    return time.thread_time() - c0


def new_way(doc, shader, words) -> tuple[float, float]:
    """(GUI-thread CPU seconds, worker CPU seconds) of the same pass."""
    from appedit_viz.render.texel_shading import ShownEdits

    c0 = time.thread_time()
    job = shader.begin_pass(np.arange(shader.units.n_units), ShownEdits.of(doc))
    c1 = time.thread_time()
    job.run(words, True)  # what the worker runs (its own thread's CPU)
    c2 = time.thread_time()
    if shader.apply_pass(job) is None:
        raise RuntimeError("the pass was stale")
    return (time.thread_time() - c2) + (c1 - c0), c2 - c1


def numpy_shading():
    """Context manager: passes shade in numpy (``srgb8(radiance(...))``), not through the
    model's fused ``srgb8_rows``: the in-process baseline of the worker's shading."""
    import contextlib

    from appedit_viz.render import shading

    @contextlib.contextmanager
    def patched():
        fused = shading.radiance_srgb8
        shading.radiance_srgb8 = lambda model, params, wi, wo, intensity=1.0, exposure=1.0: (
            shading.srgb8(shading.radiance(model, params, wi, wo, intensity), exposure))
        try:
            yield
        finally:
            shading.radiance_srgb8 = fused

    return patched()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[490])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    gauge0 = speed_gauge()
    rng = np.random.default_rng(0)
    print("| texels (= units) | GUI thread, old way ms | GUI thread, new way ms | ratio "
          "| whole pass old / new ms | worker, numpy / fused shading ms | ratio |")
    print("|---|---|---|---|---|---|---|")
    for size in args.sizes:
        doc, cids, shader = setup(size)
        new_influences(doc, cids, rng)
        shader.update(doc)
        words = np.zeros(doc.n_samples, dtype=np.uint32)
        old, gui, worker, numpy_worker = [], [], [], []
        for _ in range(args.repeats):  # alternating, so that load falls on both alike
            new_influences(doc, cids, rng)
            old.append(old_way(doc, shader, words))
            new_influences(doc, cids, rng)
            g, w = new_way(doc, shader, words)
            gui.append(g)
            worker.append(w)
            new_influences(doc, cids, rng)
            with numpy_shading():
                numpy_worker.append(new_way(doc, shader, words)[1])
        med = statistics.median
        print(f"| {doc.n_samples:,} | {med(old) * 1000:.1f} | {med(gui) * 1000:.1f} "
              f"| {med(gui) / med(old):.3f} x | {med(old) * 1000:.0f} / "
              f"{(med(gui) + med(worker)) * 1000:.0f} | {med(numpy_worker) * 1000:.1f} / "
              f"{med(worker) * 1000:.1f} | {med(worker) / med(numpy_worker):.2f} x |")
    print(f"\nmachine gauge {gauge0 * 1000:.1f} / {speed_gauge() * 1000:.1f} ms (start / end)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
