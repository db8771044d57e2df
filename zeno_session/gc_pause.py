"""No automatic garbage collection while the robot moves, so an e-stop never waits for one.

A collection holds the GIL from start to end, and no other thread of the process runs
meanwhile. In the app (Textual, numpy, the live plots) a collection of the oldest generation
came every ~5 s during a replay and took 0.12-0.2 s of CPU; on 2 loaded cores that was
0.5-1.2 s of wall time in which the terminal input thread could not send the e-stop byte
(benchmarks/bench_loop.py traces it). So the app and the loop process switch automatic
collection off from the start of a replay to its end (reference counting still frees
almost everything; cyclic garbage waits until then), and freeze the heap they start with
so that later full collections do not walk it again.
"""

from __future__ import annotations

import gc

_owners: set[int] = set()
_saved: tuple[int, int, int] | None = None
_frozen = False


def pause(owner: object, paused: bool) -> None:
    """`owner` needs automatic collection paused (True) or no longer (False); it runs again,
    with the thresholds it had, once no owner needs the pause. The pause is a zero first
    threshold, not `gc.disable()`, so a library's `gc.enable()` cannot end it early."""
    global _saved
    if paused:
        _owners.add(id(owner))
        if _saved is None:
            _saved = gc.get_threshold()
            gc.set_threshold(0, *_saved[1:])
        return
    _owners.discard(id(owner))
    if not _owners and _saved is not None:
        gc.set_threshold(*_saved)
        _saved = None


def paused() -> bool:
    """True while some owner holds the pause."""
    return bool(_owners)


def freeze_startup_heap() -> None:
    """Move every object alive now out of the collector's reach (`gc.freeze`), once per
    process: modules, classes and the first screens live as long as the process, and each
    later full collection would otherwise walk them all again. (Once: a process that starts
    many apps, a test run, would otherwise keep each finished app out of reach too.)"""
    global _frozen
    if not _frozen:
        _frozen = True
        gc.freeze()
