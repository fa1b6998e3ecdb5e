"""The painting scheduler without Qt: a manual clock and jobs the test finishes by hand."""

from __future__ import annotations

import numpy as np
import pytest
from modelhelpers import paint

from appedit_viz.core.errors import Cancelled
from appedit_viz.core.progress import Progress
from appedit_viz.core.propagation import PropagationSettings, Propagator
from appedit_viz.model.painting import DEBOUNCE_SECONDS, PaintScheduler


class ManualClock:
    """Time moves only in ``advance``; due timers fire in deadline order."""

    def __init__(self) -> None:
        self.now = 0.0
        self.timers: list[ManualTimer] = []

    def make_timer(self, seconds, callback):
        timer = ManualTimer(self, seconds, callback)
        self.timers.append(timer)
        return timer

    def advance(self, seconds: float) -> None:
        end = self.now + seconds
        while due := [t for t in self.timers if t.deadline is not None and t.deadline <= end]:
            timer = min(due, key=lambda t: t.deadline)
            self.now, timer.deadline = timer.deadline, None
            timer.callback()
        self.now = end


class ManualTimer:
    def __init__(self, clock: ManualClock, seconds: float, callback) -> None:
        self.clock, self.seconds, self.callback = clock, seconds, callback
        self.deadline: float | None = None

    def start(self) -> None:
        self.deadline = self.clock.now + self.seconds

    def stop(self) -> None:
        self.deadline = None

    def is_active(self) -> bool:
        return self.deadline is not None


class ManualJob:
    """A job whose thread runs when the test says (``run``), and whose outcome reaches
    the scheduler when the test says (``deliver``), as queued signals would."""

    def __init__(self, fn, handlers) -> None:
        self.fn, self.handlers = fn, handlers
        self.progress = Progress()
        self.previews: list = []
        self.outcome: tuple | None = None

    def cancel(self) -> None:
        self.progress.cancel()

    def is_running(self) -> bool:
        return self.outcome is None

    def wait(self, ms: int) -> None:
        if self.outcome is None:
            self.run()

    def run(self) -> None:
        try:
            self.outcome = ("done", self.fn(self.progress, self.previews.append))
        except Cancelled:
            self.outcome = ("cancelled",)

    def deliver(self) -> None:
        for payload in self.previews:
            self.handlers.preview(payload)
        kind, *args = self.outcome
        getattr(self.handlers, kind)(*args)

    def finish(self) -> None:
        self.wait(0)
        self.deliver()


class ManualRunner:
    def __init__(self) -> None:
        self.jobs: list[ManualJob] = []

    def start(self, fn, handlers) -> ManualJob:
        self.jobs.append(ManualJob(fn, handlers))
        return self.jobs[-1]


@pytest.fixture
def clock():
    return ManualClock()


@pytest.fixture
def runner():
    return ManualRunner()


@pytest.fixture
def scheduler(clock, runner):
    sched = PaintScheduler(clock.make_timer, runner)
    sched.statuses = []
    sched.events.status.connect(sched.statuses.append)
    return sched


def opened(scheduler, runner, doc):
    """The document opened and its graph built; returns the number of jobs so far."""
    scheduler.set_document(doc)
    assert len(runner.jobs) == 1 and scheduler.busy() and not scheduler.ready
    runner.jobs[0].finish()
    assert scheduler.ready and not scheduler.busy()
    return len(runner.jobs)


def direct_influence(doc):
    """The same constraints solved from scratch by a fresh propagator (direct solver)."""
    prop = Propagator(doc.dataset, doc.model,
                      PropagationSettings(graph=doc.graph_settings, solver="direct"))
    return prop.influence([c.to_core(doc.model) for c in doc.constraints]).values


def paint_two_constraints(doc, first, second) -> None:
    """Constraint "a" painted on the patches ``first``, then "b" on ``second``."""
    doc.add_constraint("a")
    paint(doc, first)
    doc.add_constraint("b")
    paint(doc, second)


def test_a_stroke_end_starts_its_solve_at_once_and_the_next_stroke_stops_it(
        scheduler, runner, clock, doc):
    jobs = opened(scheduler, runner, doc)
    doc.add_constraint("a")  # a request of the debounced kind: due in DEBOUNCE_SECONDS
    assert len(runner.jobs) == jobs and scheduler.busy()
    for k in range(5):  # five strokes with no time between them: the clock never moves
        doc.begin_stroke()
        assert all(job.progress.cancelled for job in runner.jobs[jobs:])  # none runs on
        doc.stroke_paint(np.arange(10 * k, 10 * k + 8))
        doc.end_stroke()
        assert len(runner.jobs) == jobs + k + 1 and not runner.jobs[-1].progress.cancelled
    assert clock.now == 0.0
    assert all(job.outcome is None for job in runner.jobs[jobs:])  # none was waited for
    clock.advance(1.0)  # nothing was left due: the constraint's request was answered
    assert len(runner.jobs) == jobs + 5
    for job in runner.jobs[jobs:]:
        job.finish()
    assert [job.outcome[0] for job in runner.jobs[jobs:]] == ["cancelled"] * 4 + ["done"]
    assert scheduler.solve_count == 1 and not scheduler.busy()
    assert not any("cancelled" in s for s in scheduler.statuses)
    np.testing.assert_allclose(doc.influence_matrix(), direct_influence(doc), atol=1e-4)
    assert scheduler.statuses[-1].startswith("solved in ")


def test_undo_steps_within_the_debounce_window_make_exactly_one_solve(scheduler, runner,
                                                                       clock, doc):
    jobs = opened(scheduler, runner, doc)
    doc.add_constraint("a")
    for k in range(5):
        paint(doc, np.arange(10 * k, 10 * k + 8))
    runner.jobs[-1].finish()
    jobs = len(runner.jobs)
    for _ in range(4):  # four undo steps a third of the window apart: each restarts it
        doc.do_undo()
        clock.advance(DEBOUNCE_SECONDS / 3)
    assert len(runner.jobs) == jobs and scheduler.busy()
    clock.advance(DEBOUNCE_SECONDS)
    assert len(runner.jobs) == jobs + 1
    runner.jobs[-1].finish()
    assert doc.constraints[0].count == 8
    np.testing.assert_allclose(doc.influence_matrix(), direct_influence(doc), atol=1e-4)


def test_a_stroke_that_changes_nothing_restarts_the_solve_it_stopped(scheduler, runner, clock,
                                                                    doc):
    jobs = opened(scheduler, runner, doc)
    doc.add_constraint("a")
    paint(doc, np.arange(0, 20))
    running = runner.jobs[-1]
    assert len(runner.jobs) == jobs + 1
    doc.begin_stroke()  # a click where "a" is painted already: no change
    doc.stroke_paint(np.arange(0, 5))
    assert running.progress.cancelled
    assert not doc.end_stroke()
    assert len(runner.jobs) == jobs + 2  # the stopped solve is due again, at once
    running.finish()
    runner.jobs[-1].finish()
    assert scheduler.solve_count == 1 and not scheduler.busy()
    np.testing.assert_allclose(doc.influence_matrix(), direct_influence(doc), atol=1e-4)


def test_strokes_further_apart_than_the_window_solve_each(scheduler, runner, clock, doc):
    jobs = opened(scheduler, runner, doc)
    doc.add_constraint()
    for k in range(3):
        paint(doc, [100 + k])
        clock.advance(2 * DEBOUNCE_SECONDS)
        runner.jobs[-1].finish()
    assert len(runner.jobs) == jobs + 3 and scheduler.solve_count == 3


def test_a_result_older_than_the_newest_revision_is_dropped(scheduler, runner, clock, doc):
    opened(scheduler, runner, doc)
    paint_two_constraints(doc, np.arange(0, 30), np.arange(600, 630))
    clock.advance(DEBOUNCE_SECONDS)
    old = runner.jobs[-1]
    old.run()  # its thread finished the solve ...
    assert old.previews or old.outcome[0] == "done"
    paint(doc, np.arange(630, 640))  # ... but a stroke came before its result arrived
    old.deliver()
    assert doc.influence_matrix() is None and scheduler.solve_count == 0
    clock.advance(DEBOUNCE_SECONDS)
    runner.jobs[-1].finish()
    assert scheduler.solve_count == 1
    np.testing.assert_allclose(doc.influence_matrix(), direct_influence(doc), atol=1e-4)
    # what was dropped differs where the late stroke painted
    assert doc.influence_matrix()[1, 635] - old.outcome[1].values[1, 635] > 0.1


def test_a_stroke_while_the_graph_builds_waits_and_solves_once_after(scheduler, runner, clock,
                                                                     doc):
    scheduler.set_document(doc)
    graph = runner.jobs[0]
    paint_two_constraints(doc, np.arange(0, 20), np.arange(700, 720))
    clock.advance(1.0)
    assert runner.jobs == [graph]  # waiting: no solve, and no second graph build
    graph.finish()
    assert len(runner.jobs) == 2  # the graph's end starts the one waiting solve
    runner.jobs[1].finish()
    clock.advance(1.0)
    assert len(runner.jobs) == 2 and scheduler.solve_count == 1
    np.testing.assert_allclose(doc.influence_matrix(), direct_influence(doc), atol=1e-4)


def test_cancel_reaches_the_running_solve_and_its_end_changes_nothing(scheduler, runner, clock,
                                                                     doc):
    opened(scheduler, runner, doc)
    paint_two_constraints(doc, np.arange(0, 20), np.arange(700, 720))
    clock.advance(DEBOUNCE_SECONDS)
    first = runner.jobs[-1]
    paint(doc, np.arange(720, 730))
    clock.advance(DEBOUNCE_SECONDS)
    second = runner.jobs[-1]
    assert second is not first and first.progress.cancelled and not second.progress.cancelled
    first.finish()
    assert first.outcome == ("cancelled",)  # the solve itself stopped at its next check
    assert doc.influence_matrix() is None
    assert not any("cancelled" in s for s in scheduler.statuses)  # the newer solve runs on
    second.finish()
    assert scheduler.solve_count == 1
    np.testing.assert_allclose(doc.influence_matrix(), direct_influence(doc), atol=1e-4)


def finish_all(runner) -> None:
    """Every job run to its end and its outcome delivered, oldest first."""
    for job in runner.jobs:
        if job.outcome is None:
            job.finish()


def test_cancel_all_keeps_the_previous_result(scheduler, runner, clock, doc):
    opened(scheduler, runner, doc)
    paint_two_constraints(doc, np.arange(0, 20), np.arange(700, 720))
    finish_all(runner)
    before = doc.influence_matrix().copy()
    paint(doc, np.arange(300, 340))
    clock.advance(DEBOUNCE_SECONDS)
    job = runner.jobs[-1]
    scheduler.cancel_all()
    job.finish()
    assert scheduler.statuses[-1].startswith("solve cancelled")
    np.testing.assert_array_equal(doc.influence_matrix(), before)
    assert scheduler.solve_count == 1 and not scheduler.busy()


def test_cancel_all_stops_the_stroke_solve_and_forgets_a_request_due(scheduler, runner, clock,
                                                                   doc):
    jobs = opened(scheduler, runner, doc)
    doc.add_constraint()
    paint(doc, [5, 6])
    paint(doc, [7, 8])
    doc.do_undo()  # a request due in DEBOUNCE_SECONDS
    assert len(runner.jobs) == jobs + 2 and scheduler.busy()
    scheduler.cancel_all()
    clock.advance(1.0)
    assert len(runner.jobs) == jobs + 2  # the undo's request was forgotten
    finish_all(runner)
    assert [job.outcome for job in runner.jobs[jobs:]] == [("cancelled",)] * 2
    assert not scheduler.busy() and doc.influence_matrix() is None


def test_graph_switch_stops_jobs_builds_and_undo_takes_the_cached_graph(scheduler, runner,
                                                                        clock, doc):
    opened(scheduler, runner, doc)
    paint_two_constraints(doc, np.arange(0, 20), np.arange(700, 720))
    jobs = len(runner.jobs) - 1  # the first stroke's solve was stopped by the second
    solve = runner.jobs[-1]
    runner.jobs[-2].finish()
    first = doc.graph_settings
    from dataclasses import replace

    assert doc.set_settings(graph=replace(first, alpha=0.4))
    assert solve.progress.cancelled and solve.outcome == ("cancelled",)  # stopped and waited
    build = runner.jobs[-1]
    assert len(runner.jobs) == jobs + 2 and not scheduler.ready
    solve.deliver()  # the stopped solve's late outcome does not end the new build's report
    assert not any("cancelled" in s for s in scheduler.statuses)
    build.finish()
    assert len(runner.jobs) == jobs + 3  # the build's end re-solves
    runner.jobs[-1].finish()
    assert scheduler.solve_count == 1
    np.testing.assert_allclose(doc.influence_matrix(), direct_influence(doc), atol=1e-4)
    doc.do_undo()  # back to the first graph: cached, so a solve and no build
    assert doc.graph_settings == first and scheduler.ready
    assert len(runner.jobs) == jobs + 4
    runner.jobs[-1].finish()
    assert scheduler.solve_count == 2
    np.testing.assert_allclose(doc.influence_matrix(), direct_influence(doc), atol=1e-4)


def test_switching_back_while_a_graph_builds_takes_the_cached_one(scheduler, runner, doc):
    from dataclasses import replace

    jobs = opened(scheduler, runner, doc)
    first = doc.graph_settings
    doc.set_settings(graph=replace(first, neighbors=first.neighbors + 2))
    build = runner.jobs[-1]
    assert len(runner.jobs) == jobs + 1 and not scheduler.ready
    doc.do_undo()  # back before the build ends: it is stopped, the cached graph serves
    assert build.outcome == ("cancelled",) and scheduler.ready
    build.deliver()
    assert not any("cancelled" in s for s in scheduler.statuses) and scheduler.ready
    assert len(runner.jobs) == jobs + 1  # nothing painted: no solve, no other build
    assert not scheduler.busy()


def test_a_failed_graph_settles_and_is_forgotten_with_its_settings(scheduler, runner, doc):
    from dataclasses import replace

    jobs = opened(scheduler, runner, doc)
    first = doc.graph_settings
    doc.set_settings(graph=replace(first, neighbors=first.neighbors + 2))
    build = runner.jobs[-1]
    build.outcome = ("failed", "InputError: no room")  # as a worker reports an exception
    build.deliver()
    assert not scheduler.ready and scheduler.settled
    assert scheduler.graph_failure == "graph failed: InputError: no room"
    assert scheduler.statuses[-1] == scheduler.graph_failure
    doc.do_undo()  # the first settings' graph is cached: ready, and the failure was not its
    assert scheduler.ready and scheduler.graph_failure is None
    assert len(runner.jobs) == jobs + 1


def test_a_new_document_ignores_the_old_one(scheduler, runner, clock, doc, patches):
    from appedit_viz.model.document import Document

    opened(scheduler, runner, doc)
    other = Document(patches, doc.model)
    scheduler.set_document(other)
    jobs = len(runner.jobs)
    doc.add_constraint()
    paint(doc, [1, 2, 3])
    clock.advance(1.0)
    assert len(runner.jobs) == jobs and scheduler.doc is other


def test_previews_are_sent_one_at_a_time_and_only_where_they_moved(scheduler, runner, clock,
                                                                   doc, monkeypatch):
    """A solve sends its next preview only once the last one was handled, and each
    preview carries the graph nodes whose influence moved since the last one shown
    (the solve runs on appearance nodes: previews never touch every sample)."""
    from appedit_viz.model import painting

    opened(scheduler, runner, doc)
    paint_two_constraints(doc, np.arange(0, 20), np.arange(700, 720))
    clock.advance(DEBOUNCE_SECONDS)
    runner.jobs[-1].finish()  # a finished solve: what the previews start from
    red = doc.influence_reduction
    assert red is doc.propagator.reduction()  # kept per node
    cids = [c.cid for c in doc.constraints]
    start = np.array([doc.node_influence(cid) for cid in cids])
    m = red.n_nodes
    assert start.shape == (2, m)
    steps = [start.copy() for _ in range(3)]
    steps[0][:, 100:200] = 0.5
    steps[1][:, 100:200] = 0.5  # the same again: nothing moved since the first
    steps[2][:, 100:200] = 0.5
    steps[2][:, 300:310] = 0.25
    sent = []

    def fake_solve(propagator, request, progress, preview=None, preview_interval=0.0):
        job = runner.jobs[-1]
        for k, values in enumerate(steps):
            preview(k, values)
            preview(k, values)  # a second one before the GUI thread handled the first
            sent.append(len(job.previews))
            job.handlers.preview(job.previews[-1])  # the GUI thread shows it
        return painting.SolveOutcome(red.scatter(steps[-1]), 3, 0.01, steps[-1], red)

    monkeypatch.setattr(painting, "run_solve", fake_solve)
    paint(doc, np.arange(20, 25))
    clock.advance(DEBOUNCE_SECONDS)
    job = runner.jobs[-1]
    tokens = []
    doc.events.influence.connect(lambda final: tokens.append((final, doc.influence_token)))
    job.run()
    assert sent == [1, 2, 3]  # the doubles were never sent
    rows = [payload[2] for payload in job.previews]
    moved = (np.abs(steps[0] - start) > painting.PREVIEW_TOLERANCE).any(axis=0)
    np.testing.assert_array_equal(rows[0], np.flatnonzero(moved))
    assert 0 < rows[0].size <= 100
    assert rows[1].size == 0
    np.testing.assert_array_equal(rows[2], np.arange(300, 310))
    # the previews were applied as node-row changes, and the document says which nodes
    previews = [t for final, t in tokens if not final]
    assert len(previews) == 3
    np.testing.assert_array_equal(doc.node_history.since(previews[0], red), rows[2])
    np.testing.assert_array_equal(doc.node_history.since(previews[0] - 1, red),
                                  np.union1d(rows[0], rows[2]))
    shown = np.array([doc.node_influence(cid) for cid in cids])
    # shown as sent: the last step, except where a step moved less than the tolerance
    assert np.abs(shown - steps[2]).max() <= painting.PREVIEW_TOLERANCE
    np.testing.assert_array_equal(shown, job.previews[-1][1])
    np.testing.assert_array_equal(doc.influence_matrix(), red.scatter(job.previews[-1][1]))
    assert doc.influence_matrix().shape == (2, doc.n_samples)


def test_the_first_preview_is_the_corrected_start_sent_before_the_first_iteration(
        scheduler, runner, doc):
    """A new constraint starts at 0; its first preview (iteration 0, the coarse-corrected
    start) is already far closer to the solution than that start."""
    opened(scheduler, runner, doc)
    paint_two_constraints(doc, np.arange(0, 20), np.arange(700, 720))
    finish_all(runner)
    doc.add_constraint("c")
    paint(doc, np.arange(400, 430))
    job = runner.jobs[-1]
    job.run()
    assert len(job.previews) == 1  # the next waits until the GUI thread showed this one
    it, values, rows = job.previews[0]
    outcome = job.outcome[1]  # node rows when the solve runs on the reduction
    final = outcome.values if outcome.node_values is None else outcome.node_values
    assert it == 0 and rows.size > 0
    error = np.abs(values[2] - final[2]).mean()
    assert error < 0.25 * np.abs(final[2]).mean()  # the start (0) is off by all of it
    job.deliver()
    np.testing.assert_allclose(doc.influence_matrix(), direct_influence(doc), atol=1e-4)


def stroke_solve_waiting_for_its_frame(scheduler, runner, doc):
    """A finished solve, a view that reports frames, then a new stroke whose solve runs in
    a thread: returns (job, thread, seconds when its first preview was handled)."""
    import threading
    import time

    opened(scheduler, runner, doc)
    paint_two_constraints(doc, np.arange(0, 20), np.arange(700, 720))
    finish_all(runner)
    doc.events.drawn.emit(doc.influence_token)  # what a view does after each frame
    assert scheduler.views_report_frames
    paint(doc, np.arange(400, 430))
    job = runner.jobs[-1]
    thread = threading.Thread(target=job.run)
    thread.start()
    deadline = time.perf_counter() + 30.0
    while not job.previews and thread.is_alive() and time.perf_counter() < deadline:
        time.sleep(0.001)
    assert len(job.previews) == 1
    job.handlers.preview(job.previews[0])  # the GUI thread applies it
    return job, thread, time.perf_counter()


def test_a_stroke_solve_waits_until_its_first_preview_is_drawn_then_converges(
        scheduler, runner, doc):
    """After its first preview a stroke's solve leaves the cores to the view: it neither
    iterates nor sends another preview until the view drew that preview; it then
    finishes with the direct solve's influences."""
    import time

    job, thread, shown = stroke_solve_waiting_for_its_frame(scheduler, runner, doc)
    time.sleep(0.06)
    assert thread.is_alive() and job.outcome is None and len(job.previews) == 1
    doc.events.drawn.emit(doc.influence_token - 1)  # an older frame: still waiting
    time.sleep(0.03)
    assert thread.is_alive() and len(job.previews) == 1
    doc.events.drawn.emit(doc.influence_token)
    thread.join(30.0)
    assert job.outcome[0] == "done"
    job.handlers.done(job.outcome[1])
    np.testing.assert_allclose(doc.influence_matrix(), direct_influence(doc), atol=1e-4)


def test_the_wait_for_a_frame_is_bounded_and_a_stroke_ends_it(scheduler, runner, doc,
                                                             monkeypatch):
    """A frame that never comes holds the solve FRAME_WAIT_SECONDS at most; a new stroke
    (which cancels the solve) ends the wait at once."""
    import threading
    import time

    from appedit_viz.model import painting

    monkeypatch.setattr(painting, "FRAME_WAIT_SECONDS", 0.25)
    job, thread, shown = stroke_solve_waiting_for_its_frame(scheduler, runner, doc)
    thread.join(30.0)
    assert job.outcome[0] == "done"
    assert time.perf_counter() - shown >= 0.2  # it waited (less what it took to hand over)
    job.handlers.done(job.outcome[1])
    np.testing.assert_allclose(doc.influence_matrix(), direct_influence(doc), atol=1e-4)

    paint(doc, np.arange(500, 520))
    job = runner.jobs[-1]
    thread = threading.Thread(target=job.run)
    t0 = time.perf_counter()
    thread.start()
    while not job.previews and thread.is_alive():
        time.sleep(0.001)
    job.handlers.preview(job.previews[0])
    doc.begin_stroke()  # stops the solve: its wait ends
    thread.join(30.0)
    assert job.outcome == ("cancelled",)
    assert time.perf_counter() - t0 < 0.25


def test_a_preview_is_sent_without_a_copy_and_never_written_after():
    """When every entry moved the solver's block is sent itself; a later preview that
    moved some entries writes a copy, so what the GUI thread holds never changes."""
    from appedit_viz.model.painting import PREVIEW_TOLERANCE, PreviewDiff

    diff = PreviewDiff([np.zeros(10), None], 10)
    first = np.full((2, 10), 0.5)
    sent, rows = diff.update(first)
    assert sent is first and rows.tolist() == list(range(10))
    second = first.copy()
    second[:, 3] = 0.9
    second[:, 6] += PREVIEW_TOLERANCE / 2  # too little to be sent
    later, rows = diff.update(second)
    assert rows.tolist() == [3] and later is not first
    np.testing.assert_array_equal(first, 0.5)  # the first preview as it was sent
    assert later[0, 3] == 0.9 and later[0, 6] == 0.5
    third = second.copy()
    third[:, 4] = 0.1
    last, rows = diff.update(third)
    assert rows.tolist() == [4] and later[0, 4] == 0.5 and last[0, 4] == 0.1


def test_the_frame_wait_counts_from_the_preview_applied_and_stays_bounded():
    """A preview waits in the GUI thread's queue before its pass and frame begin: the
    bound counts from when it was applied, and never exceeds twice the bound in all."""
    import threading
    import time

    from appedit_viz.core.progress import Progress
    from appedit_viz.model.painting import wait_until_drawn

    bound = 0.15
    drawn = threading.Event()
    applied: list[float | None] = [None]
    t0 = time.perf_counter()
    timer = threading.Timer(0.1, lambda: applied.__setitem__(0, time.perf_counter()))
    timer.start()
    assert not wait_until_drawn(drawn, Progress(), bound, applied_at=lambda: applied[0])
    assert time.perf_counter() - t0 >= 0.1 + bound - 0.005  # not 0.15 from the call
    timer.join()

    t0 = time.perf_counter()  # never applied (a GUI thread stuck): twice the bound
    assert not wait_until_drawn(drawn, Progress(), bound, applied_at=lambda: None)
    assert 2 * bound - 0.005 <= time.perf_counter() - t0 < 2 * bound + 1.0

    drawn.set()  # drawn: no wait at all
    t0 = time.perf_counter()
    assert wait_until_drawn(drawn, Progress(), bound, applied_at=lambda: None)
    assert time.perf_counter() - t0 < 0.1
