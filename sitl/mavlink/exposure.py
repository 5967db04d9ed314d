"""Who can reach the vehicle: loopback by default; a link on another address is reachable from the network.

The default links (`udpout:127.0.0.1:14540`, `udpout:127.0.0.1:14550`) and any link whose address is a
loopback one talk only to this machine. A `udpin` bound to 0.0.0.0 / a LAN address, or a `udpout` to a
non-loopback host, is announced on stderr as reachable from the network. With such a link anyone who can send
it a datagram can command the vehicle unless MAVLink 2 signing is on: `--signing-key HEX` signs every frame
and drops unsigned or wrongly signed ones on every link; `--require-signing` insists on that (it refuses to
start without a key), and so makes the vehicle ignore unsigned traffic on every link, exposed or not.
"""

from __future__ import annotations

import ipaddress
import socket


def is_loopback(host: str) -> bool:
    h = host.strip().strip("[]")
    if h.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(h).is_loopback
    except ValueError:
        pass
    try:
        return ipaddress.ip_address(socket.gethostbyname(h)).is_loopback
    except (OSError, ValueError):
        return False


def exposure_lines(specs, signed: bool, require_signing: bool) -> list[str]:
    """The warning lines for links reachable from the network. Raises ValueError when the flags disagree."""
    if require_signing and not signed:
        raise ValueError("--require-signing needs --signing-key HEX (no key: nothing could be verified)")
    out = []
    for spec in specs:
        if is_loopback(spec.host):
            continue
        where = f"{spec.mode}:{spec.host}:{spec.port}"
        if signed:
            out.append(f"sitl run: note: link {where} is reachable from the network; signed traffic only")
        else:
            out.append(f"sitl run: warning: link {where} is reachable from the network: anyone there can command "
                       f"the vehicle (use --signing-key HEX --require-signing)")
    return out
