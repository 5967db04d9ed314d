"""links.py follows each sender's MAVLink packet sequence numbers (sitl/mavlink/final_ack.py relies on them):
a frame whose number does not follow the one before counts as a gap, a duplicate and the wrap 255 -> 0 do not,
and every message carries its sender's count as of its own arrival."""

from __future__ import annotations

from vehicle_fixtures import free_udp_port, mavlink

from sitl.mavlink.links import MAX_SENDERS, Link, parse_url

M = mavlink


def frames(sysid: int, seqs: list[int]) -> list[bytes]:
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=190)
    out = []
    for s in seqs:
        mav.seq = s
        out.append(bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav)))
    return out


def stamps(link: Link, datagrams: list[bytes]) -> list[int | None]:
    got: list = []
    for d in datagrams:
        link._parse(d, ("127.0.0.1", 9), 0.0, got)
    return [getattr(m, "rx_gaps", None) for m in got]


def test_gaps_count_lost_and_reordered_frames_not_duplicates_or_the_wrap():
    link = Link(parse_url(f"udpin:127.0.0.1:{free_udp_port()}"))
    try:
        assert stamps(link, frames(7, [254, 255, 0, 0, 1])) == [0, 0, 0, 0, 0]  # wrap and a duplicate
        assert stamps(link, frames(7, [3, 4])) == [1, 1]  # 2 lost
        assert stamps(link, frames(7, [6, 5, 7])) == [2, 3, 4]  # a swap: 6 after 4, 5 after 6, 7 after 5
        assert stamps(link, frames(8, [10, 11])) == [0, 0]  # per sender
    finally:
        link.close()


def test_made_up_senders_fill_no_memory():
    link = Link(parse_url(f"udpin:127.0.0.1:{free_udp_port()}"))
    try:
        link._rx_seq.update({(i, 0): 0 for i in range(MAX_SENDERS)})
        assert stamps(link, frames(200, [1, 2])) == [None, None]  # not followed: no stamp, no entry
        assert len(link._rx_seq) == MAX_SENDERS
    finally:
        link.close()
