"""opnav.compile_ahead: the star-ID loops compiled in a second process on a fresh installation."""

import opnav.compile_ahead as compile_ahead
import opnav.starid.warmup as warmup


def test_nothing_starts_when_the_loops_are_cached(monkeypatch):
    monkeypatch.setattr(warmup, "missing_caches", lambda: [])
    assert compile_ahead.compile_star_id_ahead() is None


def test_missing_caches_start_a_process_that_compiles_and_is_waited_for(monkeypatch, caplog):
    monkeypatch.setattr(warmup, "missing_caches", lambda: ["search_patterns"])
    finished = []
    monkeypatch.setattr(compile_ahead.atexit, "register", lambda function, *args: finished.append((function, args)))
    child = compile_ahead.compile_star_id_ahead()
    assert child is not None and "second process" in caplog.text and "search_patterns" in caplog.text
    assert child.wait(timeout=300) == 0  # ensure_compiled ran in it (it loads the cache this test suite built)
    assert finished == [(compile_ahead._finish, (child,))]
    compile_ahead._finish(child)  # already finished: returns at once


def test_switched_off_by_the_environment(monkeypatch):
    monkeypatch.setattr(warmup, "missing_caches", lambda: ["search_patterns"])
    monkeypatch.setenv("OPNAV_COMPILE_AHEAD", "0")
    assert compile_ahead.compile_star_id_ahead() is None
