"""rant.net.lifecycle: the one signal handler turns SIGTERM (and SIGINT) into Ctrl-C."""

from __future__ import annotations

import signal
from collections.abc import Iterator

import pytest

from rant.net.lifecycle import install_signal_handlers


@pytest.fixture
def restore_handlers() -> Iterator[None]:
    saved = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_both_signals_raise_keyboard_interrupt_naming_the_signal(sig: signal.Signals,
                                                                 restore_handlers: None) -> None:
    install_signal_handlers()
    with pytest.raises(KeyboardInterrupt, match=f"signal {int(sig)}"):
        signal.raise_signal(sig)  # the handler runs before raise_signal returns


def test_sigterm_only_leaves_sigint_alone(restore_handlers: None) -> None:
    before = signal.getsignal(signal.SIGINT)
    install_signal_handlers((signal.SIGTERM,))
    assert signal.getsignal(signal.SIGINT) is before
    assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
    with pytest.raises(KeyboardInterrupt, match=f"signal {int(signal.SIGTERM)}"):
        signal.raise_signal(signal.SIGTERM)
