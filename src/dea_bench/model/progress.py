"""Progress of a model call element by element, for a caller that shows it: no output, no clock.

The full shooting solve ("neo-hookean-full") takes 0.5-20 s an element, a sweep a minute.
A caller that shows how far it is (the pre-flight, for `dea-bench check`) sets a hook with
`observe(hook)`; inside, the solve calls `hook(done, total)` after each element. The hook is
a context variable, as the solve's budget is (model/budget.py): no model function takes an
argument for it, and threads do not share it.
"""

from __future__ import annotations

import contextvars
from collections.abc import Callable, Iterator
from contextlib import contextmanager

Hook = Callable[[int, int], None]

_HOOK: contextvars.ContextVar[Hook | None] = contextvars.ContextVar("dea_bench_model_progress", default=None)


@contextmanager
def observe(hook: Hook) -> Iterator[None]:
    """Call `hook(done, total)` after each element a model solves inside the `with`."""
    token = _HOOK.set(hook)
    try:
        yield
    finally:
        _HOOK.reset(token)


def element_done(done: int, total: int) -> None:
    """Tell the caller's hook, if it set one, that `done` of `total` elements are solved."""
    hook = _HOOK.get()
    if hook is not None:
        hook(done, total)
