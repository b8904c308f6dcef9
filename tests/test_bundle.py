"""Bundles of payloads (rant/core/bundle.py): round trips, plain msgpack, malformed input."""

from __future__ import annotations

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rant.core import bundle
from rant.core.messages import Codec, WheelCmd, encode

payloads = st.lists(st.binary(max_size=300), max_size=40)


@settings(max_examples=300)
@given(items=payloads)
def test_unpack_of_pack_gives_the_payloads_back_in_order(items: list[bytes]) -> None:
    """Any list of byte strings (empty ones and an empty list included) survives a trip."""
    assert bundle.unpack(bundle.pack(items)) == items


@given(items=payloads)
def test_a_bundle_is_a_plain_msgpack_array_of_binaries(items: list[bytes]) -> None:
    """Any msgpack reader sees the list of payloads: nothing RANT-specific on the wire."""
    assert msgpack.unpackb(bundle.pack(items)) == items


def test_real_messages_round_trip_byte_for_byte() -> None:
    """Items are exactly the payloads each robot's own key would carry."""
    items = [encode(WheelCmd(tick=9, robot=r, left=0.1 * r, right=-0.2, n_up=r))
             for r in range(5)]
    out = bundle.unpack(bundle.pack(items))
    assert out == items
    codec = Codec(5)
    assert [codec.decode(WheelCmd, p).robot for p in out] == list(range(5))


@settings(max_examples=500)
@given(data=st.binary(max_size=200))
def test_arbitrary_bytes_never_raise(data: bytes) -> None:
    """Random input is a bundle or it is refused with None; it never raises."""
    out = bundle.unpack(data)
    assert out is None or (isinstance(out, list) and all(isinstance(x, bytes) for x in out))


@pytest.mark.parametrize("obj", [
    {"a": b"x"},  # a map, not an array
    b"just bytes",
    7,
    None,
    [1, 2, 3],  # items that are not byte strings
    ["text", "items"],  # str is not bin
    [b"ok", 5],  # one bad item spoils the bundle
    [[b"nested"]],
    [b"ok", None],
])
def test_well_formed_msgpack_of_the_wrong_shape_is_refused(obj: object) -> None:
    """Only an array whose every item is a byte string is a bundle."""
    assert bundle.unpack(msgpack.packb(obj)) is None


@given(items=st.lists(st.binary(min_size=1, max_size=50), min_size=1, max_size=10),
       cut=st.integers(1, 10_000))
def test_truncated_bundle_is_refused(items: list[bytes], cut: int) -> None:
    """A bundle cut anywhere before its end is refused, not read short."""
    data = bundle.pack(items)
    assert bundle.unpack(data[: cut % len(data)]) is None


def test_trailing_bytes_are_refused() -> None:
    """A valid bundle followed by anything is not a bundle."""
    assert bundle.unpack(bundle.pack([b"a"]) + b"\x00") is None


def test_limits_refuse_oversized_items_and_bundles() -> None:
    """An item above MAX_ITEM_BYTES, or more than MAX_ITEMS items, is refused whole."""
    assert bundle.unpack(bundle.pack([b"x" * bundle.MAX_ITEM_BYTES])) is not None
    assert bundle.unpack(bundle.pack([b"x" * (bundle.MAX_ITEM_BYTES + 1)])) is None
    assert len(bundle.unpack(bundle.pack([b""] * bundle.MAX_ITEMS))) == bundle.MAX_ITEMS
    assert bundle.unpack(bundle.pack([b""] * (bundle.MAX_ITEMS + 1))) is None


def test_codec_counts_a_malformed_bundle_once_and_yields_nothing() -> None:
    """Codec.unbundle: an ill-formed bundle is one invalid input and no payloads."""
    codec = Codec(3)
    assert codec.unbundle(b"\xc1") == [] and codec.invalid == 1
    assert codec.unbundle(bundle.pack([b"junk"])) == [b"junk"] and codec.invalid == 1
