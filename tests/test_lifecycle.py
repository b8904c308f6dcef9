"""rant.net.lifecycle: the one signal handler turns SIGTERM (and SIGINT) into Ctrl-C."""

from __future__ import annotations

import signal
from collections.abc import Iterator

import pytest

from rant.net.lifecycle import SignalHold, install_signal_handlers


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


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_held_during_start_up_is_raised_at_release(sig: signal.Signals,
                                                            restore_handlers: None) -> None:
    install_signal_handlers()
    raising = signal.getsignal(sig)
    with SignalHold() as hold:
        signal.raise_signal(sig)  # set-up goes on: the signal is only recorded
        assert hold.came == [int(sig)]
        with pytest.raises(KeyboardInterrupt, match=f"signal {int(sig)}"):
            hold.release()
        assert signal.getsignal(sig) is raising  # back before it raised


def test_a_hold_without_a_signal_releases_quietly_and_restores_on_failure(
        restore_handlers: None) -> None:
    install_signal_handlers()
    raising = signal.getsignal(signal.SIGTERM)
    with SignalHold() as hold:
        hold.release()
    assert signal.getsignal(signal.SIGTERM) is raising
    with pytest.raises(RuntimeError), SignalHold():
        raise RuntimeError("construction failed")  # never released: __exit__ restores
    assert signal.getsignal(signal.SIGTERM) is raising


def test_a_hold_leaves_ignored_and_default_dispositions_alone(restore_handlers: None) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with SignalHold() as hold:
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        hold.release()


def test_a_hold_off_the_main_thread_holds_nothing(restore_handlers: None) -> None:
    """Roles run as threads (rant.launch.inprocess) build a hold too: it must not fail
    (signal.signal works only in the main thread) and leaves every handler alone."""
    import threading

    install_signal_handlers()
    before = signal.getsignal(signal.SIGTERM)
    errors: list[BaseException] = []

    def role() -> None:
        try:
            with SignalHold() as hold:
                hold.release()
        except BaseException as exc:  # reported below
            errors.append(exc)

    t = threading.Thread(target=role)
    t.start()
    t.join(30)
    assert errors == [] and signal.getsignal(signal.SIGTERM) is before
