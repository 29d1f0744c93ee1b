"""Progress bars where people wait, and the package's logger.

Bars are `tqdm.auto` (a widget in Jupyter, a text bar in a terminal), shown only when a
function is called with `progress=True`. What escape_jax has to say besides its results
(stages finished, chunks resumed, cache fallbacks) goes to `logging.getLogger("escape_jax")`;
the command line shows it with `--verbose`.
"""

import contextlib
import logging


logger = logging.getLogger("escape_jax")


class _NoBar:
    def update(self, n=1):
        pass

    def set_postfix_str(self, text):
        pass


@contextlib.contextmanager
def progress_bar(enabled: bool, **kwargs):
    """A tqdm bar (closed on exit) if `enabled`, else an object that ignores updates."""
    if not enabled:
        yield _NoBar()
        return
    from tqdm.auto import tqdm

    bar = tqdm(dynamic_ncols=True, **kwargs)
    try:
        yield bar
    finally:
        bar.close()
