"""The main window and ``run_gui``: the paper's workflow with the mouse.

The window owns one document at a time; the model view and the panels bind
to it, the propagation controller runs the graph and the solves in workers.
Actions are declared once in ``ACTIONS`` (menus and shortcuts come from it).
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from pathlib import Path

from PyQt6.QtCore import QSettings, Qt, QTimer, pyqtSignal
from PyQt6.QtGui import QAction, QKeySequence
from PyQt6.QtWidgets import (
    QApplication,
    QDockWidget,
    QFileDialog,
    QLabel,
    QMainWindow,
    QMessageBox,
    QProgressBar,
    QPushButton,
    QScrollArea,
    QSizePolicy,
)
from pyvistaqt import QtInteractor

from appedit_viz.core.atomic import atomic_path, write_text_atomic
from appedit_viz.core.errors import InputError
from appedit_viz.materials import save_material
from appedit_viz.model.autosave import Autosave
from appedit_viz.model.commands import SetSettings
from appedit_viz.model.document import Document
from appedit_viz.model.editschema import edit_schema
from appedit_viz.model.session import load_session, open_source, save_session
from appedit_viz.qt.analysis import layouts
from appedit_viz.qt.analysis.context import GRAPH_SWITCH_POLL_MS
from appedit_viz.qt.analysis.docks import (
    analysis_view_state,
    install_analysis_docks,
    restore_analysis_view_state,
)
from appedit_viz.qt.model_view import ModelView
from appedit_viz.qt.panels import ConstraintPanel, EditPanel, MaterialsPanel
from appedit_viz.qt.progress_text import show_progress
from appedit_viz.qt.workers import PropagationController, Worker
from appedit_viz.render.shading import prepare_shading
from appedit_viz.render.texel_shading import prepare_texels

SK = QKeySequence.StandardKey
MAX_RECENT = 8
BUSY_REFRESH_MS = 250  # at most four progress repaints a second while a job runs
MATERIAL_FILTER = "Materials (*.npz *.vtk *.vtp *.obj *.png *.jpg *.json);;All files (*)"
# the longest progress text the bar is sized for; longer ones are elided (in full in its tooltip)
PROGRESS_SAMPLE_TEXT = "solving: iteration 9999, residual 8.8e-88 (tolerance 1e-08) 100%"

# (menu, attribute, text, shortcut, method, checkable)
ACTIONS = (
    ("&File", "open_action", "&Open...", SK.Open, "open_dialog", False),
    ("&File", "open_session_action", "Open &Session...", "Ctrl+Shift+O", "open_session_dialog",
     False),
    ("&File", "save_action", "&Save Session", SK.Save, "save_session", False),
    ("&File", "save_as_action", "Save Session &As...", SK.SaveAs, "save_session_as", False),
    ("&File", "export_action", "&Export Edited Material...", "Ctrl+E", "export_dialog", False),
    ("&File", "save_layout_action", "Save &Layout...", None, "save_layout_dialog", False),
    ("&File", "quit_action", "&Quit", SK.Quit, "close", False),
    ("&Edit", "undo_action", "&Undo", SK.Undo, "undo", False),
    ("&Edit", "redo_action", "&Redo", SK.Redo, "redo", False),
    ("&Edit", "add_constraint_action", "&Add Constraint", "Ctrl+N", "add_constraint", False),
    ("&Edit", "propagate_action", "&Propagate Now", "F5", "propagate", False),
    ("&Edit", "cancel_action", "&Cancel Computation", None, "cancel_jobs", False),
    ("&Paint", "erase_action", "&Erase Mode", "E", "toggle_erase", True),
    ("&Paint", "cancel_stroke_action", "&Cancel Stroke, Loading or Computation", "Esc",
     "escape", False),
    ("&Paint", "navigate_action", "&Navigate (mouse moves the camera)", "N", "toggle_navigate",
     True),
    ("&Paint", "smaller_action", "Brush &Smaller", "[", "brush_smaller", False),
    ("&Paint", "larger_action", "Brush &Larger", "]", "brush_larger", False),
    ("&View", "original_action", "Show &Original (before/after)", "B", "toggle_original", True),
    ("&View", "reset_camera_action", "&Reset Camera", "R", "reset_camera", False),
)


class MainWindow(QMainWindow):
    """The application window; other tools follow ``document_changed``."""

    document_changed = pyqtSignal(object)  # the new Document, after views were bound
    opened = pyqtSignal(object)  # a background open finished: None, or its InputError

    def __init__(self, settings: QSettings | None = None, autosave: Autosave | None = None):
        super().__init__()
        self.setObjectName("appeditMainWindow")
        self.setWindowTitle("appedit-viz")
        self.settings = settings or QSettings("appedit-viz", "appedit-viz")
        self.autosave = autosave or Autosave()
        self.doc: Document | None = None
        self.session_path: Path | None = None
        self._loading: str | None = None  # the source a worker is reading, if any
        self._open_worker: Worker | None = None
        self._cancelled_opens: list[Worker] = []  # readers cancelled, perhaps still running
        self._resume_after_open = False  # an open stopped this document's jobs
        self.view = ModelView(self)
        self.setCentralWidget(self.view)
        self.controller = PropagationController(self)
        self.constraints_panel = ConstraintPanel()
        self.edit_panel = EditPanel()
        self._dock("constraintsDock", "Constraints", self.constraints_panel)
        scroll = QScrollArea()
        scroll.setWidgetResizable(True)
        scroll.setWidget(self.edit_panel)
        self._dock("editDock", "Edit", scroll)
        self.materials_panel = MaterialsPanel()
        self.materials_dock = self._dock("materialsDock", "Materials", self.materials_panel)
        self._build_status()
        self._build_actions()
        self.analysis_docks = install_analysis_docks(self, None)
        self.menus["&View"].addSeparator()
        self.menus["&View"].addActions(layouts.layout_menu_actions(self))
        self._autosave_timer = QTimer(self)
        self._autosave_timer.setSingleShot(True)
        self._autosave_timer.setInterval(1000)
        self._autosave_timer.timeout.connect(self.write_autosave)
        # while another file loads, the old document's jobs must not report over it
        self.controller.status.connect(lambda t: self._loading is None and self.show_status(t))
        self.controller.busy.connect(lambda s, f: self._loading is None and self._busy(s, f))
        self.view.message.connect(self.show_status)
        self.setAcceptDrops(True)
        self.resize(1400, 900)

    # -- construction ------------------------------------------------------------------
    def _dock(self, name: str, title: str, widget) -> QDockWidget:
        dock = QDockWidget(title, self)
        dock.setObjectName(name)  # stable: saveState/restoreState and layouts rely on it
        dock.setWidget(widget)
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, dock)
        return dock

    def _build_status(self) -> None:
        self.status_label = QLabel()
        self.status_label.setMinimumWidth(80)  # elided by show_status, never pushes the bar
        self.status_label.setSizePolicy(QSizePolicy.Policy.Ignored,
                                        QSizePolicy.Policy.Preferred)
        self.progress = QProgressBar()
        # one width for every text: the buttons beside it never move
        self.progress.setFixedWidth(self.progress.fontMetrics().horizontalAdvance(
            PROGRESS_SAMPLE_TEXT) + 24)
        self.progress.setRange(0, 100)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.clicked.connect(self.cancel_jobs)
        for w in (self.progress, self.cancel_button):  # showing them never re-lays out
            policy = w.sizePolicy()  # the window (docks resized, views redrawn)
            policy.setRetainSizeWhenHidden(True)
            w.setSizePolicy(policy)
        bar = self.statusBar()
        bar.addWidget(self.status_label, 1)
        bar.addPermanentWidget(self.progress)
        bar.addPermanentWidget(self.cancel_button)
        self._busy_timer = QTimer(self)
        self._busy_timer.setSingleShot(True)
        self._busy_timer.setInterval(BUSY_REFRESH_MS)
        self._busy_timer.timeout.connect(self._show_busy)
        self._busy_pending = ("", -1.0)
        self._busy("", -1.0)

    def _build_actions(self) -> None:
        menus = {}
        for menu, attr, text, shortcut, method, checkable in ACTIONS:
            if menu not in menus:
                menus[menu] = self.menuBar().addMenu(menu)
            act = QAction(text, self)
            if shortcut is not None:
                act.setShortcut(QKeySequence(shortcut))
            act.setCheckable(checkable)
            slot = getattr(self, method)
            if checkable:
                act.toggled.connect(slot)
            else:
                act.triggered.connect(lambda _=False, s=slot: s())
            menus[menu].addAction(act)
            setattr(self, attr, act)
            if menu == "&File" and attr == "open_session_action":
                self.recent_menu = menus[menu].addMenu("Open &Recent")
        self.menus = menus
        self._fill_recent()

    # -- documents ----------------------------------------------------------------------
    def set_document(self, doc: Document, view_state: dict | None = None) -> None:
        """Bind ``doc`` to every panel and view; each view draws once, after binding
        (the views' own render calls while they rebuild are held back: each would
        be a whole synchronous frame on the GUI thread)."""
        plotters = [p for p in self.findChildren(QtInteractor) if not p.suppress_rendering]
        for plotter in plotters:
            plotter.suppress_rendering = True
        try:
            self._bind_document(doc, view_state)
        finally:
            for plotter in plotters:
                plotter.suppress_rendering = False
                if plotter is self.view.plotter:
                    self.view.request_render()
                elif plotter.isVisible():  # a hidden one draws when it is shown
                    QTimer.singleShot(0, plotter.render)

    def _bind_document(self, doc: Document, view_state: dict | None) -> None:
        self.controller.cancel_all()
        self.doc = doc
        self.view.set_document(doc)
        self.constraints_panel.set_document(doc)
        self.edit_panel.set_document(doc)
        self.materials_panel.set_document(doc)
        self.materials_dock.setVisible(bool(doc.dataset.metadata.get("materials")))
        if view_state and view_state.get("camera"):
            self.view.set_camera_state(view_state["camera"])
        for sig in (doc.events.samples, doc.events.edits, doc.events.constraints,
                    doc.events.light):
            sig.connect(lambda *_: self._autosave_timer.start())
        doc.undo.changed.connect(self._undo_changed)
        self._undo_changed()
        self.original_action.setChecked(doc.show_original)
        name = Path(doc.source).name if doc.source and not doc.source.startswith("demo:") \
            else (doc.source or "untitled")
        self.setWindowTitle(f"appedit-viz - {name} ({doc.n_samples} samples, {doc.model.name})")
        self.controller.set_document(doc)
        self.document_changed.emit(doc)
        try:
            restore_analysis_view_state(self, view_state)
        except ValueError as err:
            self.show_status(f"analysis settings of the session ignored: {err}")

    def open_path(self, path: str | Path, remember: bool = True) -> bool:
        """Open a material or a session (``.json``); errors go to a message box.

        Anything else that goes wrong is reported too, never raised: an
        exception escaping a Qt slot would abort the app and lose unsaved work.
        """
        try:
            if str(path).endswith(".json"):
                doc, view = load_session(path)
            else:
                doc, view = open_source(str(path)), {}
        except InputError as err:
            QMessageBox.warning(self, "Cannot open", str(err))
            return False
        except Exception as err:  # a bug in a reader: report it and keep running
            import traceback

            traceback.print_exc()
            QMessageBox.critical(self, "Cannot open",
                                 f"{path}: unexpected {type(err).__name__}: {err}")
            return False
        self.session_path = Path(path) if str(path).endswith(".json") else None
        self.set_document(doc, view)
        if remember:
            self._add_recent(str(Path(path).resolve()))
        return True

    def open_in_background(self, source: str | Path, remember: bool = True) -> None:
        """Read a material or a session (``.json``) in a worker; the window stays live.

        The status bar says what is loading from the start (never the previous
        file's state) and the progress bar runs; ``opened`` reports the outcome.
        """
        source = str(source)
        self._drop_open_worker()
        if self._loading is None:
            self._resume_after_open = not self.controller.ready or self.controller.busy_now()
        self.controller.cancel_all()
        self._loading = source
        self._busy(f"opening {_display_name(source)}", 0.0)
        self.progress.setRange(0, 0)  # reading a file reports no fraction: a busy bar
        self.show_status(f"opening {source} ... (Esc or Cancel stops it)")

        def job(progress, _preview):
            try:
                if source.endswith(".json"):
                    loaded = load_session(source)
                else:
                    loaded = (open_source(source), {})
                progress.check()  # cancelled while the reader ran: the result is dropped
                prepare_texels(loaded[0])  # a texture's appearances, before it is bound
                prepare_shading(loaded[0].model)  # its compiled shading, loaded here
                edit_schema(loaded[0].model)  # the edit panel's operations, tried here
            except InputError as err:  # a reader's one-line error, shown, never raised here
                return None, err
            progress.check()
            return loaded, None

        self._open_worker = w = Worker(job, self)
        w.done.connect(lambda result: w is self._open_worker
                       and self._opened(source, remember, *result))
        w.failed.connect(lambda m: w is self._open_worker and self._opened(
            source, remember, None, InputError(f"unexpected error while reading: {m}", source)))
        w.start()

    def cancel_open(self) -> bool:
        """Stop a background open (Esc, Cancel): the current document stays as it was.

        A reader cannot be interrupted: its worker is told to stop and whatever it
        reads is dropped. The jobs of the current document the open stopped run again.
        """
        if self._loading is None:
            return False
        source, self._loading = self._loading, None
        self._drop_open_worker()
        self.progress.setRange(0, 100)
        self._busy("", -1.0)
        if self.doc is None:
            self.show_status(f"opening {_display_name(source)} cancelled: no material is open "
                             f"(File > Open)")
            return True
        if self._resume_after_open:  # first: the notice below stays until a job reports
            self._resume_jobs()
        self.show_status(f"opening {_display_name(source)} cancelled; "
                         f"{_display_name(self.doc.source or 'untitled')} is still open")
        return True

    def _drop_open_worker(self) -> None:
        w, self._open_worker = self._open_worker, None
        if w is not None and w.isRunning():
            w.cancel()
            self._cancelled_opens.append(w)
        self._cancelled_opens = [c for c in self._cancelled_opens if c.isRunning()]

    def _resume_jobs(self) -> None:
        """Once the stopped jobs have ended, build the graph or solve again."""
        if self._loading is not None or self.doc is None:
            return
        if self.controller.busy_now():  # cancelled jobs end at their next check
            QTimer.singleShot(50, self._resume_jobs)
        elif not self.controller.ready:
            self.controller.build_graph()
        elif self.doc.solve_request() is not None:
            self.controller.solve_now()

    def _opened(self, source: str, remember: bool, loaded, error) -> None:
        if source != self._loading:
            return  # a newer open replaced this one, or it was cancelled
        self._loading = None
        self.progress.setRange(0, 100)
        self._busy("", -1.0)
        if error is not None:
            self.show_status(f"cannot open {source}: {error}")
            self.opened.emit(error)
            if self.doc is not None:  # at start-up the caller reports it (one line, status 2)
                QMessageBox.warning(self, "Cannot open", str(error))
            return
        doc, view = loaded
        self.session_path = Path(source) if source.endswith(".json") else None
        self.set_document(doc, view)
        if remember and not source.startswith("demo:"):
            self._add_recent(str(Path(source).resolve()))
        self.opened.emit(None)

    def loading(self) -> bool:
        return self._loading is not None

    def open_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open material", "", MATERIAL_FILTER)
        if path:
            self.open_in_background(path)

    def open_session_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open session", "", "Sessions (*.json)")
        if path:
            self.open_in_background(path)

    def view_state(self) -> dict:
        return {"camera": self.view.camera_state(), "brush_radius": self.view.radius,
                **analysis_view_state(self)}

    def save_session(self, path: str | Path | None = None) -> bool:
        if self.doc is None:
            return False
        target = Path(path) if path else self.session_path
        if target is None:
            return self.save_session_as()
        if self.doc.source is None:
            self.show_status("this material has no file: export it first, then save a session")
            return False
        save_session(target, self.doc, self.view_state())
        self.session_path = target
        self._add_recent(str(target.resolve()))
        self.show_status(f"session saved to {target}")
        return True

    def save_session_as(self) -> bool:
        path, _ = QFileDialog.getSaveFileName(self, "Save session", "", "Sessions (*.json)")
        return self.save_session(path) if path else False

    def export(self, path: str | Path) -> None:
        save_material(path, self.doc.edited_dataset())
        self.show_status(f"edited material written to {path}")

    def export_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Export edited material", "",
                                              "Materials (*.npz);;All files (*)")
        if path:
            try:
                self.export(path)
            except InputError as err:
                QMessageBox.warning(self, "Cannot export", str(err))

    # -- recent files, drag and drop ------------------------------------------------------
    def recent_files(self) -> list[str]:
        value = self.settings.value("recentFiles", [])
        return [value] if isinstance(value, str) else list(value or [])

    def _add_recent(self, path: str) -> None:
        files = [path] + [p for p in self.recent_files() if p != path]
        self.settings.setValue("recentFiles", files[:MAX_RECENT])
        self._fill_recent()

    def _fill_recent(self) -> None:
        self.recent_menu.clear()
        for p in self.recent_files():
            act = self.recent_menu.addAction(p)
            act.triggered.connect(lambda _=False, p=p: self.open_in_background(p))
        self.recent_menu.setEnabled(bool(self.recent_files()))

    def dragEnterEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        if ev.mimeData().hasUrls():
            ev.acceptProposedAction()

    def dropEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        for url in ev.mimeData().urls():
            if url.isLocalFile():
                self.open_in_background(url.toLocalFile())
                ev.acceptProposedAction()
                return

    # -- actions ---------------------------------------------------------------------
    def undo(self) -> None:
        self._history_step(redo=False)

    def redo(self) -> None:
        self._history_step(redo=True)

    def _history_step(self, redo: bool, doc: Document | None = None) -> None:
        """Undo or redo one step. A graph or solver switch first cancels the running jobs
        and waits for them on the event loop (polling), never blocking the GUI thread,
        since no job may read the propagator while its settings switch."""
        if self.doc is None or self.doc.stroke_active or doc not in (None, self.doc):
            return
        step = self.doc.undo.redo_top if redo else self.doc.undo.top
        if isinstance(step, SetSettings) and self.controller.busy_now():
            self.controller.cancel_all()
            doc = self.doc
            QTimer.singleShot(GRAPH_SWITCH_POLL_MS, lambda: self._history_step(redo, doc))
            return
        self.doc.do_redo() if redo else self.doc.do_undo()

    def _undo_changed(self) -> None:
        u = self.doc.undo
        self.undo_action.setEnabled(u.can_undo)
        self.redo_action.setEnabled(u.can_redo)
        self.undo_action.setText(f"&Undo {u.undo_label}".rstrip())
        self.redo_action.setText(f"&Redo {u.redo_label}".rstrip())

    def add_constraint(self) -> None:
        if self.doc is not None:
            self.doc.add_constraint()

    def propagate(self) -> None:
        self.controller.solve_now()

    def cancel_jobs(self) -> None:
        """The Cancel button: the open in progress, else the graph or the solve."""
        if not self.cancel_open():
            self.controller.cancel_all()

    def cancel_stroke(self) -> None:
        self.view.cancel_stroke()

    def escape(self) -> None:
        """Esc: the stroke in progress, else the open, else the running computation."""
        if not self.view.cancel_stroke() and not self.cancel_open() \
                and self.controller.busy_now():
            self.controller.cancel_all()

    def toggle_erase(self, on: bool) -> None:
        self.view.set_erase_mode(on)

    def toggle_navigate(self, on: bool) -> None:
        self.view.navigate_mode = bool(on)
        self.view.brush.hide()

    def brush_smaller(self) -> None:
        self.view.set_radius(self.view.radius / 1.25)

    def brush_larger(self) -> None:
        self.view.set_radius(self.view.radius * 1.25)

    def toggle_original(self, on: bool) -> None:
        if self.doc is not None:
            self.doc.set_show_original(on)

    def reset_camera(self) -> None:
        self.view.reset_camera()

    # -- status, autosave, layouts ------------------------------------------------------------
    def show_status(self, text: str) -> None:
        """One line in the status bar; what does not fit is elided, in full in the tooltip."""
        self._status_text = text
        self._fit_status()

    def _fit_status(self) -> None:
        text = getattr(self, "_status_text", "")
        fm = self.status_label.fontMetrics()
        width = max(self.status_label.width() - 8, 40)
        shown = fm.elidedText(text, Qt.TextElideMode.ElideRight, width)
        self.status_label.setText(shown)
        self.status_label.setToolTip(text if shown != text else "")

    def resizeEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        super().resizeEvent(ev)
        self._fit_status()

    def _busy(self, stage: str, fraction: float) -> None:
        """Show a job's stage and progress; a run of updates is shown at most every
        BUSY_REFRESH_MS (each repaint of a widget composites the whole window, 3-D
        views included, on the GUI thread), the start and the end at once."""
        self._busy_pending = (stage, fraction)
        if fraction < 0 or not self.progress.isVisible():
            self._busy_timer.stop()
            self._show_busy()
        elif not self._busy_timer.isActive():
            self._busy_timer.start()

    def _show_busy(self) -> None:
        stage, fraction = self._busy_pending
        idle = fraction < 0
        if self.progress.isVisible() == idle:
            self.progress.setVisible(not idle)
            self.cancel_button.setVisible(not idle)
        if not idle:
            show_progress(self.progress, stage, fraction)

    def idle(self) -> bool:
        return (self._loading is None and self.controller.settled
                and not self.controller.busy_now())

    def write_autosave(self, wait: bool = False) -> None:
        """Autosave the session: copied here, encoded and written on the autosave's
        writer thread unless ``wait`` (the window goes on at once)."""
        if self.doc is None:
            return
        err = self.autosave.failure()  # the previous write's, told once
        try:
            self.autosave.write(self.doc, self.view_state(), wait=wait)
        except (OSError, InputError) as failed:
            err = failed
        if err is not None:
            self.show_status(f"autosave failed: {err}")

    def offer_recovery(self) -> bool:
        """Offer every autosave left by a crashed instance, newest first; True if recovered.

        Yes reopens one, Discard deletes it, No keeps it for the next start; a
        file that fails to open is kept. Once one is recovered the others can
        only be kept or discarded (opening another would replace it).
        """
        from appedit_viz.model.autosave import Choice, describe

        buttons = QMessageBox.StandardButton

        def ask(path: Path, can_recover: bool) -> Choice:
            if can_recover:
                text = (f"appedit-viz did not exit cleanly.\nRecover the autosaved session of "
                        f"{describe(path)}?\n\nNo keeps it for the next start; Discard deletes"
                        f" it.")
                answer = QMessageBox.question(self, "Recover unsaved work?", text,
                                              buttons.Yes | buttons.No | buttons.Discard,
                                              buttons.Yes)
            else:
                text = (f"Another autosaved session was left by a crash: {describe(path)}."
                        f"\nKeep it to recover at the next start? Discard deletes it.")
                answer = QMessageBox.question(self, "Another autosave", text,
                                              buttons.Yes | buttons.Discard, buttons.Yes)
                answer = buttons.No if answer == buttons.Yes else answer
            return {buttons.Yes: Choice.RECOVER, buttons.Discard: Choice.DISCARD}.get(
                answer, Choice.KEEP)

        def reopen(path: Path) -> bool:
            if not self.open_path(path, remember=False):
                return False
            self.session_path = None  # save asks for a real place, never the autosave
            self.write_autosave(wait=True)  # the work is ours now, before the orphan goes
            return True

        return self.autosave.recover(ask, reopen) is not None

    def layout_state(self) -> dict:
        state = bytes(self.saveState().toBase64()).decode("ascii")
        return {"format": "appedit-viz-layout", "version": 1, "dock_state": state}

    def apply_layout(self, name_or_path: str) -> None:
        """A named layout of ``layouts/`` or a layout file (dock state and view settings)."""
        layouts.apply_layout(self, name_or_path)

    def save_layout_dialog(self) -> None:
        folder = layouts.layout_path(layouts.DEFAULT_LAYOUT).parent
        path, _ = QFileDialog.getSaveFileName(self, "Save layout", str(folder), "*.json")
        if path:
            write_text_atomic(path, json.dumps(self.layout_state(), indent=1) + "\n")

    def screenshot(self, path: str | Path) -> None:
        """A grab of the whole window (the VTK view included), written atomically."""
        self.view.plotter.render()
        QApplication.processEvents()
        pixmap = self.grab()
        with atomic_path(path, suffix=".png") as tmp:
            if not pixmap.save(str(tmp), "PNG"):
                raise InputError("could not write the screenshot", path)

    def closeEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        self.controller.cancel_all()
        self.controller.wait()
        for reader in [self._open_worker, *self._cancelled_opens]:
            if reader is not None:
                reader.wait()
        self._autosave_timer.stop()
        self.autosave.discard()  # a clean exit leaves nothing to recover
        self.settings.setValue("windowState", self.saveState())
        for plotter in self.findChildren(QtInteractor):
            _release_gl(plotter)
        super().closeEvent(ev)


def _release_gl(plotter: QtInteractor) -> None:
    """Finalize a view while its GL context is current, then drop pyvistaqt's hook on
    the context's ``destroyed`` signal: that slot is a ``functools.partial``, which
    PyQt may free before Qt emits ``destroyed`` when the window is deleted (a
    segfault seen intermittently in the GUI tests). The view is done with its context
    here, so nothing needs telling that it went."""
    plotter.close()
    context = plotter.context()
    if context is not None:
        with contextlib.suppress(TypeError, RuntimeError):  # nothing connected
            context.destroyed.disconnect()
        plotter._forget_context()  # noqa: SLF001  (what that slot would have done)


def _display_name(source: str) -> str:
    return source if source.startswith("demo:") else Path(source).name


def run_gui(path: str | None = None, session: str | None = None, layout: str | None = None,
            screenshot: str | None = None, splash=None, loaded=None) -> int:
    """Open the window at once, then FILE, a session or the demo behind a progress bar.

    With ``screenshot``, grab the window when everything is done and exit. A
    file that cannot be read is raised as its InputError (one line, status 2).
    ``loaded`` is a (document, view state) already read (a session checked first).
    """
    app = QApplication.instance() or QApplication(sys.argv[:1])
    window = MainWindow()
    if layout:
        window.apply_layout(layout)
    elif screenshot:
        layouts.reset_layout(window)  # screenshots show the default layout, not the last one
    else:
        layouts.restore_last_layout(window)
        saved = window.settings.value("windowState")
        if saved is not None:
            window.restoreState(saved)  # the exact arrangement the user left
    window.show()
    if splash is not None:
        splash.finish(window)
    outcome: dict = {}

    def opened(error) -> None:
        outcome["error"] = error
        if error is not None and window.doc is None:  # nothing to show: report and leave
            window.close()
            app.exit(2)
        elif error is None and not screenshot:
            window.offer_recovery()

    window.opened.connect(opened)
    if loaded is not None:
        window._loading = session
        window._opened(session, False, loaded, None)
    else:
        window.open_in_background(session or path or "demo:patches", remember=False)
    code = _screenshot_and_exit(app, window, screenshot) if screenshot else app.exec()
    if outcome.get("error") is not None and window.doc is None:
        raise outcome["error"]
    return code


def _screenshot_and_exit(app: QApplication, window: MainWindow, out: str,
                         timeout: float = 300.0) -> int:
    """Wait until the graph is built, solves are done and the view has rendered."""
    start = time.monotonic()
    result = {"code": 1}

    def poll() -> None:
        if window.idle():
            window.view.refresh()
            QTimer.singleShot(300, finish)
        elif time.monotonic() - start > timeout:
            print(f"appedit-viz: gave up waiting after {timeout:.0f} s", file=sys.stderr)
            app.exit(1)
        else:
            QTimer.singleShot(100, poll)

    def finish() -> None:
        window.screenshot(out)
        failure = window.controller.graph_failure
        if failure:  # the window shows it; the exit status says it too
            print(f"appedit-viz: {failure}", file=sys.stderr)
        result["code"] = 1 if failure else 0
        window.close()
        app.exit(0)

    QTimer.singleShot(200, poll)
    app.exec()
    return result["code"]
