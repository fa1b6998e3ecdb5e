"""Helpers for the model tests."""

from __future__ import annotations

import numpy as np

from appedit_viz.model.document import Document


def paint(doc: Document, indices, erase: bool = False) -> bool:
    doc.begin_stroke(erase=erase)
    doc.stroke_paint(np.asarray(indices))
    return doc.end_stroke()
