"""Prophesee EVT 2.0, 2.1 and 3.0 decoding: every word type, the vendor's rules, the kernels
against the plain-Python references, chunk boundaries, the encoders, the sensor table.

Expected values are written by hand from Prophesee's format pages (docs.prophesee.ai, "EVT
3.0 Format", "EVT 2.1 Format", "EVT 2.0 Format") and, where those are silent, OpenEB's
decoders (docs/formats.md lists the rules); the real file is compared with faery, an
independent decoder that agrees with the vendor on EVT 2.0.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from eventkit.errors import CorruptFileError, MissingSensorSizeError, OutOfBoundsError
from eventkit.events import EVENT_DTYPE, make_events
from eventkit.io.export import (
    EVT3_WRAP_US,
    encode_evt2,
    encode_evt2_reference,
    encode_evt3,
    encode_evt3_reference,
    export_events,
)
from eventkit.io.importers import open_source
from eventkit.io.importers.evt import (
    WordDecoder,
    decode_evt2,
    decode_evt2_reference,
    decode_evt3,
    decode_evt3_reference,
    decode_evt21,
    decode_evt21_reference,
    read_header,
)
from eventkit.io.importers.sensors import sensor_from_header

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

# --------------------------------------------------------------------------- word builders
# EVT 3.0: 4-bit type in bits 15..12.


def th(v):
    return 0x8000 | v  # EVT_TIME_HIGH


def tl(v):
    return 0x6000 | v  # EVT_TIME_LOW


def ay(y, slave=0):
    return slave << 11 | y  # EVT_ADDR_Y


def ax(x, p):
    return 0x2000 | p << 11 | x  # EVT_ADDR_X


def vb(x, p):
    return 0x3000 | p << 11 | x  # VECT_BASE_X


def v12(mask):
    return 0x4000 | mask


def v8(mask):
    return 0x5000 | mask


def trigger3(channel, value):
    return 0xA000 | channel << 8 | value


# EVT 2.0: 4-bit type in bits 31..28, 6 time bits in 27..22, x in 21..11, y in 10..0.


def cd2(p, ts, x, y):
    return p << 28 | ts << 22 | x << 11 | y


def th2(v):
    return 0x8 << 28 | v


# EVT 2.1: bits 63..32 as EVT 2.0's CD word, bits 31..0 the valid mask.


def cd21(p, ts, x, y, mask):
    return (p << 28 | ts << 22 | x << 11 | y) << 32 | mask


def th21(v):
    return (0x8 << 28 | v) << 32


def rows(events):
    return [tuple(int(e[k]) for k in "txyp") for e in events]


def both(decode, reference, words, *args, **kwargs):
    """Decode with the kernel and the reference; they must agree, counts included."""
    got, counts = decode(words, *args, **kwargs)
    want, want_counts = reference(words, *args, **kwargs)
    assert rows(got) == rows(want)
    assert counts == want_counts
    return rows(got), counts


def evt3(words, width=64, height=64, **kw):
    return both(decode_evt3, decode_evt3_reference, np.array(words, "<u2"), width, height, **kw)


def evt2(words, width=64, height=64, **kw):
    return both(decode_evt2, decode_evt2_reference, np.array(words, "<u4"), width, height, **kw)


def evt21(words, width=64, height=64, **kw):
    return both(decode_evt21, decode_evt21_reference, np.array(words, "<u8"), width, height,
                **kw)


# --------------------------------------------------------------------------- EVT 3.0


def test_evt3_every_word_type():
    words = [ay(3), ax(1, 1),  # before any TIME_HIGH: skipped
             th(2), tl(5), ay(4, slave=1), ax(7, 1),  # bit 11 of ADDR_Y is not part of y
             vb(10, 0), v12(0b1000_0000_0101), v8(0b1000_0001),  # x 10, 12, 21; 22, 29
             trigger3(1, 1), 0xE014, 0xF123, 0xF456, 0x7009,  # OTHERS + CONTINUED 12, 12, 4
             0x1000, 0x9000, 0xB000, 0xC000, 0xD000,  # reserved types
             tl(6), ax(0, 0)]
    events, counts = evt3(words)
    t = 2 * 4096 + 5
    assert events == [(t, 7, 4, 1), (t, 10, 4, 0), (t, 12, 4, 0), (t, 21, 4, 0),
                      (t, 22, 4, 0), (t, 29, 4, 0), (t + 1, 0, 4, 0)]
    assert counts["decoded"] == {"events": 7, "triggers": 1, "time_loops": 0,
                                 "time_high_backwards": 0}
    assert counts["skipped_words"] == {"before_first_time_high": 2, "others": 1,
                                       "continued": 3, "unknown_type": 5, "without_addr_y": 0,
                                       "vector_without_base": 0}


def test_evt3_two_time_lows_in_a_row_the_last_wins():
    # faery keeps the first when the second is smaller; the vendor's decoder takes the last.
    events, _ = evt3([th(1), ay(0), tl(20), tl(9), ax(3, 1), tl(30), tl(31), ax(4, 0)])
    assert [e[0] for e in events] == [4096 + 9, 4096 + 31]


def test_evt3_time_high_resets_time_low_and_loops():
    words = [th(0xFFE), tl(100), ay(1), ax(1, 1),
             th(0xFFE), ax(2, 1),  # the same TIME_HIGH again keeps TIME_LOW
             th(0xFFF), ax(3, 1),  # a new one resets it to 0 until the next TIME_LOW
             th(0x001), tl(7), ax(4, 1),  # went back by >= 2**11: a loop of 2**24 µs
             th(0x000), ax(5, 1),  # back by less: no loop, time goes back (counted)
             th(0x900), th(0x0FF), tl(1), ax(6, 0)]  # back by 0x801 >= 2**11: a loop
    events, counts = evt3(words, t0=10)
    base = 10 + 0xFFE * 4096
    assert [e[0] for e in events] == [
        base + 100, base + 100, 10 + 0xFFF * 4096, 10 + EVT3_WRAP_US + 4096 + 7,
        10 + EVT3_WRAP_US, 10 + 2 * EVT3_WRAP_US + 0xFF * 4096 + 1]
    assert counts["decoded"]["time_loops"] == 2
    assert counts["decoded"]["time_high_backwards"] == 1


def test_evt3_vectors_without_y_or_base_are_skipped_and_counted():
    words = [th(0), v12(0xFFF), ax(1, 1),  # no y yet
             ay(2), v8(0xFF),  # no base yet
             vb(60, 1), v12(0b1111), v8(0b1),  # x 60..63, then 72: outside a 64-wide sensor
             ]
    with pytest.raises(OutOfBoundsError, match=r"word 7, 0x5001\): an event at x=72, y=2"):
        decode_evt3(np.array(words, "<u2"), 64, 64)
    with pytest.raises(OutOfBoundsError, match=r"word 7, 0x5001\): an event at x=72, y=2"):
        decode_evt3_reference(np.array(words, "<u2"), 64, 64)
    events, counts = evt3(words[:-1])
    assert [e[1] for e in events] == [60, 61, 62, 63] and {e[3] for e in events} == {1}
    assert counts["skipped_words"]["without_addr_y"] == 2
    assert counts["skipped_words"]["vector_without_base"] == 1


def test_evt3_y_outside_the_sensor_is_an_error_naming_the_word():
    with pytest.raises(OutOfBoundsError, match="byte 4 .*x=1, y=70 lies outside the 64x64"):
        decode_evt3(np.array([th(0), ay(70), ax(1, 0)], "<u2"), 64, 64)


# --------------------------------------------------------------------------- EVT 2.0


def test_evt2_every_word_type_and_the_34_bit_loop():
    top = (1 << 28) - 1
    words = [cd2(1, 0, 1, 1),  # before any TIME_HIGH: skipped
             th2(5), cd2(1, 3, 2, 3), cd2(0, 63, 4, 5),
             0xA << 28 | 7 << 22 | 1 << 8 | 1, 0xE << 28, 0xF << 28, 0x2 << 28, 0x9 << 28,
             th2(top), cd2(1, 1, 6, 7),
             th2(0), cd2(0, 2, 8, 9),  # from the largest value to 0: a loop of 2**34 µs
             th2(100), th2(40), cd2(1, 0, 1, 1)]  # back, but far from a loop
    events, counts = evt2(words)
    assert events == [(5 * 64 + 3, 2, 3, 1), (5 * 64 + 63, 4, 5, 0), (top * 64 + 1, 6, 7, 1),
                      ((1 << 34) + 2, 8, 9, 0), ((1 << 34) + 40 * 64, 1, 1, 1)]
    assert counts["decoded"] == {"events": 5, "triggers": 1, "time_loops": 1,
                                 "time_high_backwards": 1}
    assert counts["skipped_words"] == {"before_first_time_high": 1, "others": 1,
                                       "continued": 1, "unknown_type": 2}


def test_evt2_loop_slack_is_openebs():
    # OpenEB counts a loop once the base drops by 2**34 - 64 - 10000 µs or more.
    top = (1 << 28) - 1
    near = top - 156  # a drop of 156 * 64 = 9984 µs less than the largest: still a loop
    events, counts = evt2([th2(top), th2(0), th2(near), th2(0), cd2(1, 0, 0, 0)])
    assert counts["decoded"]["time_loops"] == 2 and events[0][0] == 2 << 34
    _, counts = evt2([th2(top - 200), th2(0)])
    assert counts["decoded"] == {"events": 0, "triggers": 0, "time_loops": 0,
                                 "time_high_backwards": 1}


# --------------------------------------------------------------------------- EVT 2.1


def swap_halves(word):
    return (word & 0xFFFFFFFF) << 32 | word >> 32


def test_evt21_vectors_masks_and_the_legacy_layout():
    top = (1 << 28) - 1
    words = [cd21(1, 0, 0, 0, 1),  # before any TIME_HIGH
             th21(2), cd21(1, 5, 32, 3, 0b1011 | 1 << 31), cd21(0, 6, 0, 4, 0),
             0xA << 60 | 1 << 32, 0xE << 60, 0xF << 60, 0x3 << 60,
             th21(top), th21(0), cd21(0, 1, 0, 63, 1 << 5)]  # an exact loop
    events, counts = evt21(words)
    t = 2 * 64 + 5
    assert events == [(t, 32, 3, 1), (t, 33, 3, 1), (t, 35, 3, 1), (t, 63, 3, 1),
                      ((1 << 34) + 1, 5, 63, 0)]
    assert counts["decoded"] == {"events": 5, "triggers": 1, "time_loops": 1,
                                 "time_high_backwards": 0}
    assert counts["skipped_words"] == {"before_first_time_high": 1, "others": 1,
                                       "continued": 1, "unknown_type": 1}
    legacy, legacy_counts = evt21([swap_halves(w) for w in words], legacy=True)
    assert (legacy, legacy_counts) == (events, counts)
    # EVT 2.1 counts a loop only from the largest value to 0 (OpenEB), not from near it.
    _, counts = evt21([th21(top - 1), th21(0)])
    assert counts["decoded"]["time_loops"] == 0


# --------------------------------------------------------------------------- random streams


@st.composite
def evt3_streams(draw):
    """Valid EVT 3.0 word streams on a 2048x2048 sensor: every word type, time wraps,
    repeated TIME_LOWs, vectors of 12 and 8 anywhere after a base."""
    words = [th(draw(st.integers(0, 0xFFF)))]
    high = words[0] & 0xFFF
    for _ in range(draw(st.integers(0, 120))):
        kind = draw(st.sampled_from("hlyxvtoc?"))
        if kind == "h":
            high = (high + draw(st.sampled_from([0, 1, 2, 3000]))) & 0xFFF
            words.append(th(high))
        elif kind == "l":
            words.append(tl(draw(st.integers(0, 0xFFF))))
        elif kind == "y":
            words.append(ay(draw(st.integers(0, 2047)), draw(st.integers(0, 1))))
        elif kind == "x":
            words.append(ax(draw(st.integers(0, 2047)), draw(st.integers(0, 1))))
        elif kind == "v":
            words.append(vb(draw(st.integers(0, 2048 - 36)), draw(st.integers(0, 1))))
            for size in draw(st.lists(st.sampled_from([12, 8]), max_size=3)):
                mask = draw(st.integers(0, (1 << size) - 1))
                words.append(v12(mask) if size == 12 else v8(mask))
        elif kind == "t":
            words.append(trigger3(draw(st.integers(0, 15)), draw(st.integers(0, 1))))
        elif kind == "o":
            words += [0xE000 | draw(st.integers(0, 0xFFF)), 0xF000 | 5, 0x7000 | 1]
        else:
            words.append(draw(st.sampled_from([0x1000, 0x9000, 0xB000, 0xC000, 0xD000])))
    return np.array(words, "<u2")


def feed_in_pieces(version, words, cuts, capacity, **kwargs):
    decoder = WordDecoder(version, 2048, 2048, capacity=capacity, **kwargs)
    bounds = [0, *sorted(cuts), len(words)]
    parts = [e for a, b in zip(bounds[:-1], bounds[1:], strict=True)
             for e in decoder.feed(words[a:b])]
    assert all(len(e) == capacity for e in parts)  # feed yields full arrays only
    rest = list(decoder.finish())
    assert len(rest) <= 1 and all(0 < len(e) < capacity for e in rest)
    events = np.concatenate(parts + rest) if parts or rest else np.empty(0, EVENT_DTYPE)
    return rows(events), decoder.summary()


@SETTINGS
@given(evt3_streams(), st.data())
def test_evt3_kernel_equals_reference_and_any_cut(words, data):
    want = evt3(words, 2048, 2048, t0=123)
    cuts = data.draw(st.lists(st.integers(0, len(words)), max_size=8))
    capacity = data.draw(st.integers(1, 100))
    assert feed_in_pieces("evt3", words, cuts, capacity, t0=123) == want
    assert feed_in_pieces("evt3", words, range(len(words)), 7, t0=123) == want  # word by word


@st.composite
def evt2x_streams(draw, version):
    top = (1 << 28) - 1
    words, high = [], draw(st.integers(0, top))
    for _ in range(draw(st.integers(0, 80))):
        kind = draw(st.sampled_from("hhcceo?"))
        if kind == "h":
            step = draw(st.sampled_from([0, 1, 5, top - high, top - high + 1]))
            high = (high + step) & top
            head = th2(high)
        elif kind == "c":
            head = cd2(draw(st.integers(0, 1)), draw(st.integers(0, 63)),
                       draw(st.integers(0, 2047 - 31)), draw(st.integers(0, 2047)))
        elif kind == "e":
            head = 0xA << 28 | draw(st.integers(0, 63)) << 22 | draw(st.integers(0, 1))
        elif kind == "o":
            head = draw(st.sampled_from([0xE, 0xF])) << 28 | draw(st.integers(0, 1 << 20))
        else:
            head = draw(st.sampled_from([0x2, 0x9, 0xB])) << 28
        if version == "evt2":
            words.append(head)
        else:
            words.append(head << 32 | draw(st.integers(0, (1 << 32) - 1)))
    return np.array(words, "<u4" if version == "evt2" else "<u8")


@SETTINGS
@given(evt2x_streams("evt2"), st.data())
def test_evt2_kernel_equals_reference_and_any_cut(words, data):
    want = evt2(words, 2048, 2048)
    cuts = data.draw(st.lists(st.integers(0, len(words)), max_size=8))
    assert feed_in_pieces("evt2", words, cuts, data.draw(st.integers(1, 100))) == want


@SETTINGS
@given(evt2x_streams("evt2.1"), st.data(), st.booleans())
def test_evt21_kernel_equals_reference_and_any_cut(words, data, legacy):
    if legacy:
        words = np.array([swap_halves(int(w)) for w in words], "<u8")
    want = evt21(words, 2048, 2048, legacy=legacy)
    cuts = data.draw(st.lists(st.integers(0, len(words)), max_size=8))
    assert feed_in_pieces("evt2.1", words, cuts, data.draw(st.integers(1, 100)),
                          legacy=legacy) == want


@pytest.mark.parametrize("version, dtype", [("evt3", "<u2"), ("evt2", "<u4"),
                                            ("evt2.1", "<u8")])
def test_garbage_gives_the_same_events_or_error_as_the_reference(version, dtype):
    """Random words on a small sensor: both stop at the same word with the same message,
    or both decode the same events; never a hang, never another exception."""
    decode, reference = {"evt3": (decode_evt3, decode_evt3_reference),
                         "evt2": (decode_evt2, decode_evt2_reference),
                         "evt2.1": (decode_evt21, decode_evt21_reference)}[version]
    rng = np.random.default_rng(7)
    for _ in range(40):
        words = rng.integers(0, np.iinfo(dtype).max, 400, dtype=np.uint64,
                             endpoint=True).astype(dtype)
        outcome = []
        for f in (decode, reference):
            try:
                events, counts = f(words, 640, 480)
                outcome.append((rows(events), counts))
            except OutOfBoundsError as e:
                outcome.append(str(e))
        assert outcome[0] == outcome[1]


# --------------------------------------------------------------------------- encoders


@st.composite
def event_streams(draw, wrap):
    n = draw(st.integers(0, 40))
    gaps = st.one_of(st.just(0), st.integers(0, 5000), st.integers(wrap - 5000, wrap + 5000),
                     st.integers(0, 3 * wrap))
    t = np.cumsum(np.array(draw(st.lists(gaps, min_size=n, max_size=n)), np.int64))
    x = draw(st.lists(st.integers(0, 2047), min_size=n, max_size=n))
    y = draw(st.lists(st.integers(0, 2047), min_size=n, max_size=n))
    p = draw(st.lists(st.integers(0, 1), min_size=n, max_size=n))
    return make_events(t, x, y, p)


@SETTINGS
@given(event_streams(EVT3_WRAP_US))
def test_evt3_encoder_equals_reference_and_round_trips(events):
    words = encode_evt3(events)
    np.testing.assert_array_equal(words, encode_evt3_reference(events))
    assert evt3(words, 2048, 2048)[0] == rows(events)


@SETTINGS
@given(event_streams(1 << 34))
def test_evt2_encoder_equals_reference_and_round_trips(events):
    words = encode_evt2(events)
    np.testing.assert_array_equal(words, encode_evt2_reference(events))
    assert evt2(words, 2048, 2048)[0] == rows(events)


def test_export_evt3_across_wraps_reads_back_and_counts_loops(tmp_path):
    t = np.array([7, 100, EVT3_WRAP_US - 1, EVT3_WRAP_US + 2, 5 * EVT3_WRAP_US], np.int64)
    events = make_events(t + 1_000_000_000, [0, 1, 2, 3, 4], [5, 5, 6, 6, 0], [1, 0, 1, 0, 1])
    out = tmp_path / "wrap.raw"
    export_events(out, "evt3", [events[:2], events[2:]], width=8, height=8)
    src = open_source(out)
    got = np.concatenate(list(src.chunks()))
    assert rows(got) == rows(events)
    assert src.extra["decoded"]["time_loops"] == 4  # the last is 5 * 2**24 - 7 µs after t0
    assert read_header(out).t0 == 1_000_000_007


# --------------------------------------------------------------------------- files


def raw_file(path, header, words):
    path.write_bytes(header + np.asarray(words).tobytes())
    return path


def test_files_name_the_byte_of_an_event_outside_the_sensor(tmp_path):
    header = b"% evt 3.0\n% geometry 32x32\n% end\n"
    path = raw_file(tmp_path / "o.raw", header, np.array([th(0), ay(3), ax(40, 1)], "<u2"))
    with pytest.raises(OutOfBoundsError) as info:
        list(open_source(path).chunks())
    message = str(info.value)
    assert str(path) in message and f"byte {len(header) + 4}" in message
    assert "x=40" in message and "32x32" in message and "\n" not in message


def test_cut_and_garbage_files(tmp_path):
    header = b"% evt 2.0\n% plugin_name hal_plugin_gen41_evk3\n"
    rng = np.random.default_rng(3)
    garbage = raw_file(tmp_path / "g.raw", header, rng.integers(0, 2**32, 100_000, np.uint32))
    with pytest.raises(OutOfBoundsError, match=r"g\.raw: byte \d+ \(EVT 2\.0 word \d+"):
        list(open_source(garbage).chunks())
    cut = raw_file(tmp_path / "c.raw", header, np.array([th2(0), cd2(1, 0, 1, 1)], "<u4"))
    cut.write_bytes(cut.read_bytes()[:-1])
    with pytest.raises(CorruptFileError, match="mid-word"):
        open_source(cut)


def test_header_t0_and_size_rules(tmp_path):
    words = np.array([th(1), tl(2), ay(3), ax(4, 1)], "<u2")
    path = raw_file(tmp_path / "a.raw", b"% evt 3.0\n% t0 1000\n% sensor_name IMX636\n", words)
    src = open_source(path)
    assert (src.width, src.height, src.extra["size_from"]) == (
        1280, 720, "sensor_name IMX636 (Sony/Prophesee IMX636 HD)")
    assert rows(np.concatenate(list(src.chunks()))) == [(1000 + 4096 + 2, 4, 3, 1)]
    with pytest.raises(CorruptFileError, match="t0"):
        open_source(raw_file(tmp_path / "b.raw", b"% evt 3.0\n% t0 -5\n", words))
    with pytest.raises(MissingSensorSizeError, match=r"c\.raw.*--width/--height"):
        open_source(raw_file(tmp_path / "c.raw", b"% evt 3.0\n% plugin_name x\n", words))
    legacy = raw_file(tmp_path / "d.raw", b"% format EVT21;endianness=legacy;height=720;"
                      b"width=1280\n% end\n", np.array([swap_halves(th21(1)),
                                                        swap_halves(cd21(1, 3, 0, 2, 6))],
                                                       "<u8"))
    src = open_source(legacy)
    assert src.format == "evt2" and src.extra["version"] == "2.1"
    assert rows(np.concatenate(list(src.chunks()))) == [(67, 1, 2, 1), (67, 2, 2, 1)]


@pytest.mark.parametrize("fields, size", [
    ({"plugin_name": "hal_plugin_gen3_fx3"}, (640, 480)),
    ({"plugin_name": "hal_plugin_gen31_evk3"}, (640, 480)),
    ({"plugin_name": "hal_plugin_gen41_evk3"}, (1280, 720)),
    ({"plugin_name": "hal_plugin_gen41_evk2"}, (1280, 720)),
    ({"plugin_name": "hal_plugin_imx636_evk4"}, (1280, 720)),
    ({"plugin_name": "hal_plugin_prophesee", "system_ID": "64"}, (320, 320)),
    ({"plugin_name": "hal_plugin_prophesee", "sensor_generation": "4.1"}, (1280, 720)),
    ({"plugin_name": "hal_plugin_prophesee", "sensor_generation": "4.2"}, None),  # ambiguous
    ({"plugin_name": "hal_plugin_gen3_fx3", "subsystem_ID": "1283"}, None),  # Gen3 ATIS HVGA
    ({"system_ID": "21"}, (640, 480)),
    ({}, None),
])
def test_sensor_table(fields, size):
    found = sensor_from_header(fields)
    assert (None if found is None else (found[0].width, found[0].height)) == size


# --------------------------------------------------------------------------- the real file


def test_sparklers_matches_faery_and_the_reference(shared_data, run_cli):
    import faery

    path = shared_data / "prophesee_sparklers_evt2.raw"  # README: 521,252 events, 640x480
    src = open_source(path, chunk_size=100_000)
    assert (src.format, src.width, src.height) == ("evt2", 640, 480)  # from plugin_name
    events = np.concatenate(list(src.chunks()))
    assert len(events) == 521_252
    assert (int(events["x"].max()), int(events["y"].max())) == (639, 479)
    assert round((int(events["t"][-1]) - int(events["t"][0])) / 1e6, 3) == 0.096
    assert src.extra["decoded"] == {"events": 521_252, "triggers": 0, "time_loops": 0,
                                    "time_high_backwards": 0}
    header = read_header(path)
    words = np.fromfile(path, "<u4", offset=header.data_offset)
    reference, counts = decode_evt2_reference(words, 640, 480)
    assert rows(reference) == rows(events) and counts["decoded"] == src.extra["decoded"]
    # faery (its own EVT 2.0 reader) agrees event for event on this file.
    theirs = np.concatenate(list(faery.events_stream_from_file(
        path, dimensions_fallback=(640, 480), file_type="evt")))
    for ours, name in (("t", "t"), ("x", "x"), ("y", "y"), ("p", "on")):
        np.testing.assert_array_equal(events[ours], theirs[name].astype(events[ours].dtype))
    status, out, _ = run_cli("info", path, "--json")
    summary = json.loads(out)
    assert status == 0 and summary["extra"]["skipped_words"]["others"] == 0
    assert summary["extra"]["decoded"]["events"] == summary["events"] == 521_252


def test_convert_keeps_what_the_decoder_counted(shared_data, tmp_path):
    # the counts are complete only once the stream is read: convert stores them at its end
    from eventkit.io.convert import convert
    from eventkit.io.recording import Recording

    out = tmp_path / "sparklers.h5"
    convert(shared_data / "prophesee_sparklers_evt2.raw", out, progress=False)
    with Recording(out) as rec:
        imported, n = rec.config["import"], len(rec)
    assert imported["decoded"]["events"] == 521_252 == n
    assert set(imported["skipped_words"]) >= {"others", "continued"}
