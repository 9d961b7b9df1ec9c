"""``plim web``: the commissioning page for a plim-sensor, in a browser.

    plim web TARGET [--slave N] [--baud B --parity P --stop S] [--listen HOST:PORT]
             [--password-file FILE] [--focal-px F] [--frame-height PX]

TARGET is a serial device (Modbus RTU) or tcp:HOST:PORT, as for ``plim
read``. The page (plim.webapp; docs/commissioning.md) shows the live
reading, what the detector saw, the alignment against its ranges, the
configuration form, backup and restore, tape manifests and the bus scan.

It listens on 127.0.0.1:8080 unless told otherwise. --listen on an address
beyond loopback needs a password: --password-file FILE (its first line) or
the environment variable PLIM_WEB_PASSWORD; the page asks for it once per
browser session. Stop it with Ctrl-C.
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import re
import sys
from typing import Optional, TextIO, Tuple

from .argtypes import float_arg as _float, int_arg as _int
from .cmd_modbus import _link_args
from .modbus import ModbusUsageError

__all__ = ["register", "cmd_web", "parse_listen"]


def parse_listen(text: str) -> Tuple[str, int]:
    """(host, port) from ``HOST:PORT``, ``:PORT`` (loopback) or ``[::1]:PORT``."""
    m = re.fullmatch(r"(\[([0-9A-Fa-f:.]+)\]|([^:\[\]]*)):(\d+)", text.strip())
    if not m:
        raise ModbusUsageError(f"--listen {text!r}: expected HOST:PORT, e.g. 127.0.0.1:8080")
    host = m.group(2) or m.group(3) or "127.0.0.1"
    port = int(m.group(4))
    if not 0 <= port <= 65535:
        raise ModbusUsageError(f"--listen {text!r}: port must be 0..65535")
    return host, port


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _password(args) -> Optional[str]:
    if args.password_file:
        try:
            with open(args.password_file, encoding="utf-8") as f:
                pw = f.readline().rstrip("\r\n")
        except OSError as e:
            raise ModbusUsageError(f"--password-file {args.password_file}: "
                                   f"{e.strerror or e}") from None
        if not pw:
            raise ModbusUsageError(f"--password-file {args.password_file}: the first line "
                                   "is empty")
        return pw
    return os.environ.get("PLIM_WEB_PASSWORD") or None


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "web", help="the commissioning page for a plim-sensor, in a browser",
        description="Serve a page for commissioning one plim-sensor: live reading and chart, "
                    "the detector's view (snapshot), alignment gauges, the configuration "
                    "form (checked before anything is written; the sensor's write lock "
                    "applies), backup and restore, tape manifests, the bus scan.",
        epilog=__doc__.split("\n\n", 2)[2], formatter_class=argparse.RawDescriptionHelpFormatter)
    _link_args(p, retries=False)
    p.add_argument("--listen", default="127.0.0.1:8080",
                   help="HOST:PORT to serve the page on (default 127.0.0.1:8080; port 0 "
                        "picks a free one; beyond loopback a password is required)")
    p.add_argument("--password-file", metavar="FILE",
                   help="the page's password, the first line of FILE (else the environment "
                        "variable PLIM_WEB_PASSWORD)")
    p.add_argument("--focal-px", type=_float,
                   help="the lens's focal length in pixels (focal length / pixel pitch, e.g. "
                        "8 mm / 3 um = 2667), for the stand-off gauge: the pinhole model of "
                        "plim render --focal-px")
    p.add_argument("--frame-height", type=_int,
                   help="the camera frame's height, px (the lateral offset's range)")
    p.set_defaults(func=cmd_web)


def cmd_web(args, out: TextIO) -> int:
    from . import modbus as mb
    from .webapp import Link, create_app

    host, port = parse_listen(args.listen)
    password = _password(args)
    loopback = is_loopback(host)
    if not loopback and password is None:
        raise ModbusUsageError(f"--listen {args.listen} is beyond loopback: give a password "
                               "(--password-file FILE or PLIM_WEB_PASSWORD)")
    optics = None
    if args.focal_px is not None:
        if not 0 < args.focal_px <= 1e6:
            raise ModbusUsageError(f"--focal-px must be in (0, 1000000] (got {args.focal_px:g})")
        optics = {"focal_px": args.focal_px}
    if args.frame_height is not None and not 1 <= args.frame_height <= 65535:
        raise ModbusUsageError(f"--frame-height must be 1..65535 px (got {args.frame_height})")
    if not 1 <= args.slave <= 247:
        raise ModbusUsageError(f"--slave must be 1..247 (got {args.slave})")
    if not 0 < args.timeout <= 60:
        raise ModbusUsageError(f"--timeout must be in (0, 60] s (got {args.timeout:g})")
    link = Link(args.target, slave=args.slave, baud=args.baud, parity=args.parity,
                stop=args.stop, timeout=args.timeout)
    app = create_app(link, password=password, loopback_only=loopback, optics=optics,
                     frame_height=args.frame_height)

    import logging

    from werkzeug.serving import make_server

    logging.getLogger("werkzeug").setLevel(logging.WARNING)  # not a line per poll

    try:
        server = make_server(host, port, app, threaded=True)
    except OSError as e:
        raise mb.ModbusError(f"cannot listen on {args.listen}: {e.strerror or e}") from None
    bound = server.socket.getsockname()
    shown = f"[{bound[0]}]" if ":" in bound[0] else bound[0]
    print(f"plim web: {link.describe()}; the page is at http://{shown}:{bound[1]}/ "
          f"(Ctrl-C stops)", file=sys.stderr, flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
        link.close()
    return 0
