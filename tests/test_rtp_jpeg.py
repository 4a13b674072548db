"""RTP/JPEG (RFC 2435) packets from the camera's JPEG files, read back field by field."""

from __future__ import annotations

import random
import struct

import cv2
import numpy as np
import pytest

from sar_common.rtp_jpeg import (
    CLOCK_HZ,
    PAYLOAD_TYPE,
    RtpJpegDepacketiser,
    RtpJpegPacketiser,
    parse_jpeg,
    parse_rtp,
    sdp,
    timestamp_90k,
)


def _image(h: int = 256, w: int = 320, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (h // 8, w // 8, 3), np.uint8)
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_LINEAR)


def _jpeg(img: np.ndarray, *params: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90, *params])
    assert ok
    return buf.tobytes()


def _decode(jpeg: bytes) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None
    return img


def _dqt_tables(jpeg: bytes) -> bytes:
    """The file's quantization tables by id, 64 bytes each, read independently of the module."""
    tables: dict[int, bytes] = {}
    i = 2
    while jpeg[i + 1] != 0xDA:
        n = int.from_bytes(jpeg[i + 2 : i + 4], "big")
        if jpeg[i + 1] == 0xDB:
            seg = jpeg[i + 4 : i + 2 + n]
            for k in range(0, len(seg), 65):
                tables[seg[k]] = seg[k + 1 : k + 65]
        i += 2 + n
    return tables[0] + tables[1]


def test_rtp_and_main_jpeg_headers_follow_rfc_2435():
    jpeg = _jpeg(_image())
    pk = RtpJpegPacketiser(max_packet=1000, ssrc=0x12345678, first_seq=0xFFFE)
    packets = pk.packetise(jpeg, 123456)
    assert len(packets) >= 3 and all(len(p) <= 1000 for p in packets)
    offset = 0
    for i, packet in enumerate(packets):
        b0, b1, seq, ts, ssrc = struct.unpack(">BBHII", packet[:12])
        assert b0 == 0x80  # version 2, no padding, extension or CSRC
        assert b1 & 0x7F == PAYLOAD_TYPE == 26
        assert bool(b1 & 0x80) == (i == len(packets) - 1)  # marker on the last only
        assert seq == (0xFFFE + i) & 0xFFFF  # wraps past 65535
        assert ts == 123456 and ssrc == 0x12345678
        type_specific, off_hi, off_lo, type_, q, w, h = struct.unpack(">BBHBBBB", packet[12:20])
        assert type_specific == 0 and (off_hi << 16 | off_lo) == offset
        assert (type_, q, w, h) == (1, 255, 320 // 8, 256 // 8)  # 4:2:0, tables in band
        data = packet[20:]
        if i == 0:
            mbz, precision, length = struct.unpack(">BBH", data[:4])
            assert (mbz, precision, length) == (0, 0, 128)
            assert data[4:132] == _dqt_tables(jpeg)
            data = data[132:]
        offset += len(data)
    # the fragments are the scan: everything after the SOS header, up to the EOI marker
    sos = jpeg.index(b"\xff\xda")
    scan_start = sos + 2 + int.from_bytes(jpeg[sos + 2 : sos + 4], "big")
    assert offset == len(jpeg) - 2 - scan_start
    assert pk.packetise(jpeg, 0)[0][2:4] == ((0xFFFE + len(packets)) & 0xFFFF).to_bytes(2, "big")


def test_type_0_for_422_and_a_random_ssrc():
    jpeg = _jpeg(_image(), cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_422)
    assert parse_jpeg(jpeg).type == 0
    a, b = RtpJpegPacketiser(), RtpJpegPacketiser()
    first_a = parse_rtp(a.packetise(jpeg, 0)[0])
    assert first_a.payload[4] == 0
    assert first_a.ssrc != parse_rtp(b.packetise(jpeg, 0)[0]).ssrc  # 2**-32 to collide


@pytest.mark.parametrize(
    "sampling",
    [cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_422],
)
@pytest.mark.parametrize("size", [(256, 320), (64, 48), (480, 640)])
def test_reassembled_frames_decode_to_the_same_pixels(sampling, size):
    img = _image(*size, seed=size[0])
    jpeg = _jpeg(img, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, sampling)
    packets = RtpJpegPacketiser(max_packet=600).packetise(jpeg, timestamp_90k(12.5))
    random.Random(1).shuffle(packets)  # UDP may reorder a frame's packets
    d = RtpJpegDepacketiser()
    got = [f for f in map(d.feed, packets) if f is not None]
    assert len(got) == 1 and got[0].timestamp == 12.5 * CLOCK_HZ
    assert np.array_equal(_decode(got[0].jpeg), _decode(jpeg))
    assert d.bad == 0 and d.dropped == 0


def test_a_lost_packet_loses_its_frame_and_the_next_frame_still_comes():
    pk = RtpJpegPacketiser()
    one, two = _jpeg(_image(seed=1)), _jpeg(_image(seed=2))
    first = pk.packetise(one, 0)
    second = pk.packetise(two, 9000)
    d = RtpJpegDepacketiser()
    assert [d.feed(p) for p in first[:1] + first[2:]] == [None] * (len(first) - 1)
    got = [f for f in map(d.feed, second) if f is not None]
    assert d.dropped == 1 and len(got) == 1 and got[0].timestamp == 9000
    assert np.array_equal(_decode(got[0].jpeg), _decode(two))


def test_junk_packets_are_counted_not_fatal():
    d = RtpJpegDepacketiser()
    jpeg = _jpeg(_image())
    good = RtpJpegPacketiser().packetise(jpeg, 7)
    rng = random.Random(0)
    junk = [b"", b"\x80", bytes(40), b"\x40" + bytes(30)]  # empty, short, version 0 and 1
    junk += [bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 200))) for _ in range(50)]
    junk += [good[0][:15], good[0][:20]]  # cut inside the main and the table header
    for packet in junk:
        assert d.feed(packet) is None
    assert d.bad >= 4
    got = [f for f in map(d.feed, good) if f is not None]
    assert len(got) == 1 and np.array_equal(_decode(got[0].jpeg), _decode(jpeg))


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda: b"not a jpeg", "SOI"),
        (lambda: _jpeg(_image()[:, :, 0]), "component"),
        (lambda: _jpeg(_image(), cv2.IMWRITE_JPEG_PROGRESSIVE, 1), "baseline"),
        (lambda: _jpeg(_image(), cv2.IMWRITE_JPEG_OPTIMIZE, 1), "Huffman"),
        (lambda: _jpeg(_image(), cv2.IMWRITE_JPEG_RST_INTERVAL, 4), "restart"),
        (lambda: _jpeg(_image(256, 324)), "width 324"),
        (lambda: _jpeg(_image(), cv2.IMWRITE_JPEG_SAMPLING_FACTOR, 0x111111), "sampling"),
        (lambda: _jpeg(_image())[:300], "past the file"),
    ],
)
def test_jpegs_rtp_cannot_carry_are_refused_with_the_reason(make, words):
    with pytest.raises(ValueError, match=words):
        RtpJpegPacketiser().packetise(make(), 0)


def test_packet_size_and_sdp_bounds():
    with pytest.raises(ValueError, match="leaves no room"):
        RtpJpegPacketiser(max_packet=100)
    with pytest.raises(ValueError, match="leaves no room"):
        RtpJpegPacketiser().packetise(_jpeg(_image()), 0, max_packet=150)
    text = sdp(5600, "192.168.1.20")
    lines = text.split("\r\n")
    assert lines[0] == "v=0" and "c=IN IP4 192.168.1.20" in lines
    assert "m=video 5600 RTP/AVP 26" in lines and "a=rtpmap:26 JPEG/90000" in lines
    with pytest.raises(ValueError, match="RTP port 0"):
        sdp(0)


def test_timestamps_are_90_khz_and_wrap_at_32_bits():
    assert timestamp_90k(1.0) == 90000
    assert timestamp_90k(2**32 / 90000 + 1.0) == 90000
