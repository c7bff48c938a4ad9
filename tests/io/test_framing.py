"""The one header reader (:mod:`navsvc.io.framing`) against pymavlink's own framing.

Every reader of a MAVLink header calls :func:`framing.header` and :func:`framing.frame_length`
(or their compiled twins, the same source): here they are checked against what pymavlink packs,
for both versions, signed and not, and at the short and foreign edges.
"""

import numpy as np
import pytest
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink2

from navsvc.io import framing


class _Sink:
    def write(self, _b):
        pass


def _frames():
    out = []
    for seq, (sysid, compid) in enumerate([(1, 1), (255, 190), (7, 200)]):
        for mod in (mavlink2, mavlink1):
            m = mod.MAVLink(_Sink(), srcSystem=sysid, srcComponent=compid)
            m.seq = seq * 40
            msgs = [m.raw_imu_encode(123456, 1, -2, 3, 4, -5, 6, 7, 8, 9),
                    m.heartbeat_encode(2, 3, 0, 0, 4)]
            if mod is mavlink2:
                msgs.append(m.odometry_encode(1, 1, 2, 0.5, 0.5, 0.5, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0,
                                              [float("nan")] * 21, [float("nan")] * 21))
            for msg in msgs:
                out.append((mod, msg, bytes(msg.pack(m)), sysid, compid, m.seq))
                m.seq = (m.seq + 1) % 256
    signer = mavlink2.MAVLink(_Sink(), srcSystem=3, srcComponent=4)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.link_id = 1
    signer.signing.sign_outgoing = True
    msg = signer.heartbeat_encode(2, 3, 0, 0, 4)
    out.append((mavlink2, msg, bytes(msg.pack(signer)), 3, 4, 0))
    return out


@pytest.mark.parametrize("case", range(len(_frames())))
def test_header_and_length_are_pymavlinks(case):
    mod, msg, frame, sysid, compid, seq = _frames()[case]
    hlen, plen, iflags, h_seq, h_sysid, h_compid, msgid = framing.header(frame, 0, len(frame))
    assert (h_sysid, h_compid, msgid) == (sysid, compid, msg.get_msgId())
    assert h_seq == seq
    assert hlen == (10 if mod is mavlink2 else 6)
    assert hlen + plen + 2 + (framing.SIG_LEN if iflags else 0) == len(frame)
    assert framing.frame_length(frame, 0, len(frame)) == len(frame)
    assert framing.frame_msgid(frame) == msg.get_msgId()
    # the compiled twin reads the same, and frame_at finds the frame whole and good
    buf = np.frombuffer(b"\x00" * 3 + frame, np.uint8)
    assert framing.header_kernel(buf, 3, len(buf)) == (hlen, plen, iflags, h_seq, h_sysid, h_compid, msgid)
    assert framing.frame_length_kernel(buf, 3, len(buf)) == len(frame)
    assert framing.frame_at(buf, 3, len(buf)) == (framing.GOOD, len(frame), hlen, plen, msgid, iflags)


def test_short_and_foreign_bytes():
    frame = _frames()[0][2]
    assert framing.header(frame[:9], 0, 9) == (0,) * 7
    assert framing.frame_msgid(frame[:9]) == -1
    assert framing.frame_msgid(b"") == -1
    assert framing.frame_length(frame, 0, 2) == -1
    assert framing.frame_length(b"\x55\x09\x00", 0, 3) == 0  # no magic byte
    assert framing.frame_length(b"\xfd\x09\x02", 0, 3) == 0  # incompatibility flags we do not know
    assert framing.frame_length(b"\xfd\x09\x01", 0, 3) == 12 + 9 + framing.SIG_LEN
    assert framing.frame_length(b"\xfe\x09\x00", 0, 3) == 8 + 9
