"""The server of ``plim web``: a commissioning page for one plim-sensor.

A Flask application (the ``web`` extra) that talks to the sensor over
Modbus RTU or TCP with plim.modbus and serves one page (web_static/: the
HTML, the script and the style sheet, nothing fetched from elsewhere).
``plim web`` (plim.cmd_web) runs it; docs/commissioning.md is the guide.

What the page reads, with GET (no GET changes anything on the sensor):

* ``/api/info``: the link, the register table (units, ranges, defaults,
  help), the alignment limits and the optics given on the command line;
* ``/api/reading``: one reading, the measurement block (plim.modbus.Sensor.read);
* ``/api/config``: every configuration register, raw and in its text form;
* ``/api/backup``: the whole configuration as the file ``plim config dump``
  writes (``plim config load`` and ``/api/restore`` take it back);
* ``/api/scan``: the state of a bus scan.

What it writes, with POST of a JSON body: ``/api/config`` (registers by
name, every value checked against the map before anything is sent),
``/api/command`` (save, defaults, unlock, lock), ``/api/preset``,
``/api/restore``, ``/api/manifest`` (a tape manifest: the tape's family, ID
and pitch), ``/api/snapshot`` (the sensor freezes a frame on command
snapshot; the reply is what the detector saw in it, plim.snapshot, or 404
"snapshot not available on this sensor"), ``/api/scan`` (start one),
``/api/connect`` (another slave or line setting found by the scan). Every write goes to the sensor, which
applies its own write protection (the write lock, --read-only): a refused
write comes back as the sensor's exception, named.

Cross-site requests are refused: every POST must come with an Origin header
naming this server and the session's token (header X-PLIM-Token, given to
the page in a meta tag of /), and its body must be JSON (a form of another
site can send none). Served on loopback, the Host header must name loopback
(a DNS name rebound to 127.0.0.1 is refused); beyond loopback a password is
required (plim.cmd_web), asked once per session on /login.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import os
import secrets
import threading
import time
from typing import Callable, Dict, List, Optional

from flask import Flask, Response, jsonify, request, send_from_directory, session

from . import cmd_modbus
from . import manifest as mf
from . import modbus as mb
from . import sequence as sq
from .registers import BY_NAME, MAP_VERSION, REGISTERS, STATUS_BITS

STATIC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "web_static")

#: the envelope the detector holds its accuracy over (docs/conventions.md
#: sections 3 and 4): pixels per bit at the reference point, at least this
#: many bits in view, the tape's angle in a frame
PPB_MIN, PPB_MAX = 2.5, 12.0
MIN_BITS_IN_VIEW = 32
ANGLE_MAX_DEG = 3.0

#: the commands the page sends (register command's names)
PAGE_COMMANDS = ("save", "defaults", "unlock", "lock")

NO_SNAPSHOT = "snapshot not available on this sensor"

#: largest request body taken (a configuration file or a manifest)
MAX_BODY = 256 * 1024


class Refused(Exception):
    """A request the server refuses before anything is sent (HTTP STATUS)."""

    def __init__(self, message: str, status: int = 400, **extra):
        super().__init__(message)
        self.status = status
        self.extra = extra


# ------------------------------------------------------------------ the link


class Link:
    """The sensor behind the page: one plim.modbus.Sensor, one request at a
    time (the pages' polls, writes and a scan share it), opened again after
    a failure. A connection kept from an earlier call that is found lost
    (plim-sensor closes a TCP client idle longer than its --tcp-idle-s,
    120 s by default) is opened again and the call made once more, so that
    the page shows no error after an idle time."""

    def __init__(self, target: str, *, slave: int = 1, baud: int = 19200, parity: str = "E",
                 stop: int = 1, timeout: float = 1.0, connect: Callable = mb.connect):
        mb.parse_target(target, baud=baud, parity=parity, stop=stop)  # usage errors now
        self.target, self.slave, self.baud = target, slave, baud
        self.parity, self.stop, self.timeout = parity, stop, timeout
        self._connect = connect
        self._sensor: Optional[mb.Sensor] = None
        self.lock = threading.Lock()
        self.busy: Optional[str] = None   # why the link is taken (a scan)

    @property
    def kind(self) -> str:
        return mb.parse_target(self.target).kind

    def describe(self) -> str:
        link = mb.parse_target(self.target, baud=self.baud, parity=self.parity, stop=self.stop)
        return f"slave {self.slave} on {link}"

    def close(self) -> None:
        if self._sensor is not None:
            self._sensor.close()
            self._sensor = None

    def run(self, fn: Callable[[mb.Sensor], object], wait: float = 5.0):
        """FN(sensor) with the link to itself; a ModbusError without an
        exception code closes the link (the next call opens it again). When
        the connection kept from an earlier call is lost under FN
        (mb.ConnectionLost), it is opened again and FN called once more;
        a connection opened by this call is not retried. (Every FN the page
        runs may be run twice: reads, and writes of values or commands that
        leave the same state when repeated.) Refused at once (503) while a
        scan has the link."""
        if self.busy:
            raise Refused(f"the link is busy ({self.busy})", 503)
        if not self.lock.acquire(timeout=wait):
            raise Refused(f"the link is busy ({self.busy or 'another request'})", 503)
        try:
            if self.busy:
                raise Refused(f"the link is busy ({self.busy})", 503)
            kept = self._sensor is not None
            try:
                return self._call(fn)
            except mb.ConnectionLost:
                if not kept:
                    raise
            # the connection kept from an earlier call was lost (the sensor
            # closed it): once more, on a new one
            return self._call(fn)
        finally:
            self.lock.release()

    def _call(self, fn: Callable[[mb.Sensor], object]):
        if self._sensor is None:
            self._sensor = self._connect(self.target, slave=self.slave, baud=self.baud,
                                         parity=self.parity, stop=self.stop,
                                         timeout=self.timeout)
        try:
            return fn(self._sensor)
        except mb.ModbusError as e:
            if e.code is None:  # no reply, a lost connection: open again next time
                self.close()
            raise


# ------------------------------------------------------------------ the table


def register_table() -> List[dict]:
    """The configuration registers as the page's form takes them: values in
    their text form (plim.modbus.value_text: baud in baud, coded registers
    by name), with units, range, default and help."""
    out = []
    for reg in REGISTERS:
        if reg.access != "rw":
            continue
        factor, unit = mb.host_scale(reg)
        entry = {
            "name": reg.name, "addr": reg.addr, "type": reg.type, "doc": reg.doc,
            "unit": "" if unit in ("-", "code") else unit,
            "default": mb.value_text(reg.name, reg.default),
            "min": None, "max": None, "choices": None,
            "at_restart": reg.name in ("slave", "baud", "parity", "stop"),
        }
        if reg.names:
            entry["choices"] = [nm for _, nm in reg.names]
        elif reg.values is not None:
            entry["choices"] = [mb.value_text(reg.name, v) for v in reg.values]
        else:
            entry["min"] = int(mb.value_text(reg.name, reg.min))
            entry["max"] = int(mb.value_text(reg.name, reg.max))
        out.append(entry)
    return out


def parse_values(values) -> Dict[str, int]:
    """The raw values of a write from the page, {name: text form}, every one
    checked against the map (plim.modbus.parse_value) before any is sent:
    Refused with {"errors": {name: message}} when one is bad."""
    if not isinstance(values, dict) or not values:
        raise Refused("expected {\"values\": {NAME: VALUE, ...}} with at least one register")
    raw: Dict[str, int] = {}
    errors: Dict[str, str] = {}
    for name, text in values.items():
        try:
            reg = mb.lookup(str(name))
            if reg.access != "rw":
                raise mb.ModbusUsageError(f"{name} is not a configuration register")
            if isinstance(text, bool) or not isinstance(text, (str, int)):
                raise mb.ModbusUsageError(f"{name}={text!r} is not a value")
            raw[reg.name] = mb.parse_value(reg.name, str(text))
        except mb.ModbusUsageError as e:
            errors[str(name)] = str(e)
    if errors:
        raise Refused("nothing written: " + "; ".join(errors.values()), 400, errors=errors)
    return raw


def tape_values(text: str, where: str = "manifest") -> Dict[str, int]:
    """The registers a tape manifest sets (tape_degree, tape_id, pitch),
    read by the rules of plim.manifest and checked against the map."""
    obj = mf.parse(text.encode("utf-8"), where)
    tape = mf.tape_of(obj, where)
    values = {"tape_degree": tape.degree, "tape_id": tape.ident, "pitch": tape.pitch_um}
    for name, value in values.items():
        try:
            mb.check(name, value)
        except mb.ModbusUsageError as e:
            raise Refused(f"{where}: the sensor cannot take this tape: {e}") from None
    return values


def _sensor_error(e: mb.ModbusError) -> Refused:
    """A failed request as the page shows it: a refused write named."""
    if e.code == 0x01:
        return Refused(f"the sensor refused it: {e} (write-protected: the write lock is on "
                       "and locked, or the sensor runs read-only)", 409)
    if e.code is not None:
        return Refused(f"the sensor refused it: {e}", 409)
    return Refused(str(e), 502)


# ------------------------------------------------------------------ scans


class Scan:
    """One bus scan at a time, in a thread of its own, with the link taken."""

    def __init__(self, link: Link):
        self.link = link
        self.state: dict = {"running": False, "found": [], "notes": [], "done": 0, "total": 0}
        self._lock = threading.Lock()

    def snapshot(self) -> dict:
        with self._lock:
            return json.loads(json.dumps(self.state))

    def start(self, baud: str, parity: str, slaves: str, timeout: float) -> dict:
        link = mb.parse_target(self.link.target)
        try:
            addresses = cmd_modbus.parse_slaves(str(slaves))
            lines = cmd_modbus.scan_settings(link, str(baud), str(parity))
        except mb.ModbusUsageError as e:
            raise Refused(str(e)) from None
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) \
                or not 0 < timeout <= 10:
            raise Refused(f"timeout must be in (0, 10] s (got {timeout!r})")
        with self._lock:
            if self.state["running"]:
                raise Refused("a scan is running", 409)
            if not self.link.lock.acquire(timeout=5):
                raise Refused("the link is busy", 503)
            self.link.busy = "a bus scan"
            self.link.close()  # the scan opens the line at each setting itself
            self.link.lock.release()
            self.state = {"running": True, "found": [], "notes": [], "done": 0,
                          "total": len(lines) * len(addresses), "started": time.time()}
        threading.Thread(target=self._run, args=(lines, addresses, float(timeout)),
                         daemon=True).start()
        return self.snapshot()

    def _run(self, lines, addresses, timeout) -> None:
        def step(what):
            with self._lock:
                self.state["done"] += 1
                self.state["at"] = what

        def note(kind, text, value=0):
            with self._lock:
                if kind == "skipped":
                    self.state["done"] += value
                elif kind == "line":
                    text = f"scanning {text}, {value:.3g} s per address"
                self.state["notes"].append(text)

        try:
            with self.link.lock:
                for line, where in cmd_modbus.scan_bus(
                        self.link.target, lines, addresses, stop=self.link.stop,
                        timeout=timeout, step=step, note=note):
                    fields = dict(kv.split("=", 1) for kv in line.split())
                    with self._lock:
                        self.state["found"].append({"line": line, "where": where, **fields})
        except (mb.ModbusError, mb.ModbusUsageError) as e:
            with self._lock:
                self.state["notes"].append(f"error: {e}")
        finally:
            self.link.busy = None
            with self._lock:
                self.state["running"] = False
                self.state["took_s"] = round(time.time() - self.state["started"], 1)


# ------------------------------------------------------------------ the app


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _host_name(host_header: str) -> str:
    """The name part of a Host header (``[::1]:8080`` -> ``::1``)."""
    h = host_header.strip()
    if h.startswith("["):
        return h[1:h.find("]")] if "]" in h else h
    return h.rsplit(":", 1)[0] if h.count(":") == 1 else h


def create_app(link: Link, *, password: Optional[str] = None, loopback_only: bool = True,
               optics: Optional[dict] = None, frame_height: Optional[int] = None) -> Flask:
    """The application for LINK. PASSWORD: asked once per session (required
    by plim.cmd_web beyond loopback). LOOPBACK_ONLY: the Host header must name
    loopback. OPTICS: {"focal_px"} for the stand-off, or None.
    FRAME_HEIGHT: the camera's frame height in px, for the lateral range."""
    app = Flask(__name__, static_folder=None)
    app.secret_key = secrets.token_bytes(32)
    app.config.update(SESSION_COOKIE_NAME="plim_web_session", SESSION_COOKIE_HTTPONLY=True,
                      SESSION_COOKIE_SAMESITE="Strict", MAX_CONTENT_LENGTH=MAX_BODY)
    scan = Scan(link)
    app.extensions["plim"] = {"link": link, "scan": scan, "writes": 0, "refused": 0}
    stats = app.extensions["plim"]

    def token() -> str:
        if "token" not in session:
            session["token"] = secrets.token_urlsafe(32)
        return session["token"]

    def authed() -> bool:
        return password is None or session.get("auth") is True

    def refuse(message: str, status: int = 403):
        stats["refused"] += 1
        return jsonify(error=message), status

    def check_origin() -> Optional[str]:
        """Why a write does not come from this server's own page, or None."""
        origin = request.headers.get("Origin")
        if not origin:
            return "cross-site request refused: no Origin header"
        if origin != request.host_url.rstrip("/"):
            return f"cross-site request refused: Origin {origin} is not this server"
        return None

    @app.before_request
    def _guard():
        if loopback_only and not _is_loopback(_host_name(request.host)):
            return refuse(f"Host {request.host} is not loopback: refused", 403)
        if request.method not in ("GET", "HEAD", "POST"):
            return refuse(f"method {request.method} not allowed", 405)
        if request.method == "POST":
            why = check_origin()
            if why:
                return refuse(why)
            if request.path == "/login":
                return None
            if not authed():
                return refuse("log in first", 401)
            sent = request.headers.get("X-PLIM-Token", "")
            if "token" not in session or not hmac.compare_digest(sent, session["token"]):
                return refuse("cross-site request refused: no valid session token "
                              "(reload the page)")
            if not request.is_json:
                return refuse("the body must be JSON (Content-Type: application/json)", 415)
            return None
        if not authed() and request.path not in ("/login", "/static/style.css"):
            if request.path.startswith("/api/"):
                return refuse("log in first", 401)
            return send_from_directory(STATIC, "login.html")
        return None

    @app.after_request
    def _headers(rsp: Response) -> Response:
        rsp.headers["X-Frame-Options"] = "DENY"
        rsp.headers["X-Content-Type-Options"] = "nosniff"
        # no referrer to other sites; "no-referrer" would make the browser
        # send "Origin: null" with the login form's post, refused above
        rsp.headers["Referrer-Policy"] = "same-origin"
        rsp.headers["Content-Security-Policy"] = (
            "default-src 'self'; img-src 'self' data: blob:; style-src 'self'; "
            "script-src 'self'; connect-src 'self'; frame-ancestors 'none'; "
            "form-action 'self'")
        if request.path.startswith("/api/"):
            rsp.headers["Cache-Control"] = "no-store"
        return rsp

    @app.errorhandler(Refused)
    def _refused(e: Refused):
        return jsonify(error=str(e), **e.extra), e.status

    @app.errorhandler(mb.ModbusError)
    def _modbus_error(e: mb.ModbusError):
        r = _sensor_error(e)
        return jsonify(error=str(r)), r.status

    @app.errorhandler(413)
    def _too_large(e):
        return jsonify(error=f"request larger than {MAX_BODY // 1024} KiB"), 413

    def body() -> dict:
        data = request.get_json(silent=True)
        if not isinstance(data, dict):
            raise Refused("the body must be a JSON object")
        return data

    def wrote(fn: Callable[[mb.Sensor], object]):
        """Run a write on the sensor; a refusal becomes the page's message."""
        try:
            out = link.run(fn)
        except mb.ModbusError as e:
            raise _sensor_error(e) from None
        stats["writes"] += 1
        return out

    # -- the page

    @app.get("/")
    def index():
        with open(os.path.join(STATIC, "index.html"), encoding="utf-8") as f:
            html = f.read()
        return Response(html.replace("{{TOKEN}}", token()), mimetype="text/html")

    @app.get("/favicon.ico")
    def favicon():
        return Response(status=204)

    @app.get("/static/<path:name>")
    def static_file(name):
        return send_from_directory(STATIC, name)

    @app.get("/login")
    def login_page():
        return send_from_directory(STATIC, "login.html")

    @app.post("/login")
    def login():
        if password is None:
            return jsonify(ok=True)
        given = request.form.get("password", "")
        if not hmac.compare_digest(given.encode(), password.encode()):
            time.sleep(1.0)  # a guess a second at most
            stats["refused"] += 1
            return Response("wrong password", 403, mimetype="text/plain")
        session.clear()
        session["auth"] = True
        token()
        return Response("", 303, headers={"Location": "/"})

    # -- reads

    @app.get("/api/info")
    def info():
        settings = link.run(lambda s: s.settings())
        return jsonify(
            link=link.describe(), target=link.target, kind=link.kind, slave=link.slave,
            host_map_version=MAP_VERSION, settings=settings, registers=register_table(),
            status_bits=[{"bit": b, "name": n} for b, n in STATUS_BITS],
            limits={"ppb": [PPB_MIN, PPB_MAX], "min_bits_in_view": MIN_BITS_IN_VIEW,
                    "angle_deg": [-ANGLE_MAX_DEG, ANGLE_MAX_DEG],
                    "lateral_px": ([-frame_height / 2, frame_height / 2]
                                   if frame_height else None)},
            optics=optics, commands=list(PAGE_COMMANDS),
            preset_range=[BY_NAME["preset"].min, BY_NAME["preset"].max])

    @app.get("/api/reading")
    def reading():
        r = link.run(lambda s: s.read())
        r["host_time"] = time.time()
        return jsonify(r)

    @app.get("/api/config")
    def config():
        raw = link.run(lambda s: s.get_config())
        return jsonify(raw=raw, text={n: mb.value_text(n, v) for n, v in raw.items()})

    @app.get("/api/backup")
    def backup():
        text = link.run(cmd_modbus.dump_text)
        name = f"plim-config-slave{link.slave}-{time.strftime('%Y%m%d-%H%M%S')}.txt"
        return Response(text, mimetype="text/plain",
                        headers={"Content-Disposition": f"attachment; filename={name}"})

    @app.post("/api/snapshot")
    def snapshot():
        # a POST: the sensor freezes a frame on command snapshot (a write)
        try:
            from . import snapshot as snap  # plim.snapshot: a sensor with snapshots
        except ImportError:
            return jsonify(error=NO_SNAPSHOT), 404
        failed = getattr(snap, "SnapshotError", mb.ModbusError)

        def take(s):
            s.open()
            try:
                return snap.fetch(s._client, s.slave)
            except failed as e:
                if getattr(e, "lost", False):  # the link's retry on a new connection
                    raise mb.ConnectionLost(str(e)) from None
                raise

        try:
            data = link.run(take)
        except (failed, mb.ModbusError) as e:
            code = getattr(e, "code", None)
            if code in (0x02, 0x03):  # no snapshot block, no command snapshot
                return jsonify(error=NO_SNAPSHOT, detail=str(e)), 404
            if code is None:
                link.close()
            raise _sensor_error(mb.ModbusError(f"taking a snapshot: {e}", code)) from None
        return jsonify(data)

    @app.get("/api/scan")
    def scan_state():
        return jsonify(scan.snapshot())

    # -- writes

    @app.post("/api/config")
    def write_config():
        values = parse_values(body().get("values"))
        wrote(lambda s: s.set_many(values))
        raw = link.run(lambda s: s.get_config())
        return jsonify(written={n: mb.value_text(n, v) for n, v in values.items()},
                       raw=raw, text={n: mb.value_text(n, v) for n, v in raw.items()})

    @app.post("/api/command")
    def command():
        name = body().get("name")
        if name not in PAGE_COMMANDS:
            raise Refused(f"no command {name!r} (commands: {', '.join(PAGE_COMMANDS)})")
        try:
            wrote(lambda s: s.command(name))
        except Refused as e:
            if name == "save" and "exception 04" in str(e):
                raise Refused(f"{e}: the sensor could not save (started without --config, "
                              "or its file cannot be written)", e.status) from None
            if name == "save" and "exception 06" in str(e):
                raise Refused(f"{e}: at most one save a second", e.status) from None
            raise
        return jsonify(done=name)

    @app.post("/api/preset")
    def preset():
        position = body().get("position_um")
        if position is not None:
            if isinstance(position, bool) or not isinstance(position, int):
                raise Refused(f"position_um={position!r} is not an integer (um)")
            try:
                mb.check("preset", position)
            except mb.ModbusUsageError as e:
                raise Refused(f"nothing written: {e}") from None
        offset = wrote(lambda s: s.preset(position))
        return jsonify(offset=offset, text=mb.value_text("offset", offset))

    @app.post("/api/restore")
    def restore():
        data = body()
        text, save = data.get("text"), bool(data.get("save"))
        if not isinstance(text, str):
            raise Refused("expected {\"text\": the configuration file}")
        where = str(data.get("name") or "the file")
        try:
            values = cmd_modbus.parse_dump(text, where)
        except mb.ModbusUsageError as e:
            raise Refused(f"nothing written: {e}") from None
        version = cmd_modbus._dump_version(text)

        def load(s: mb.Sensor):
            if version is not None and version != s.settings()["map_version"] \
                    and not data.get("force"):
                raise Refused(f"nothing written: {where} is of register map version {version}, "
                              "the sensor's is another", 409)
            whole = s.get_config()
            whole.update(values)
            s.set_config(whole)  # one write of every register: all or nothing
            if save:
                s.command("save")
            return s.get_config()

        raw = wrote(load)
        return jsonify(restored=len(values), saved=save, raw=raw,
                       text={n: mb.value_text(n, v) for n, v in raw.items()})

    @app.post("/api/manifest")
    def apply_manifest():
        data = body()
        text = data.get("text")
        if not isinstance(text, str):
            raise Refused("expected {\"text\": the manifest, tape.json}")
        where = str(data.get("name") or "the manifest")
        try:
            values = tape_values(text, where)
        except mf.ManifestError as e:
            raise Refused(f"nothing written: {e}") from None
        wrote(lambda s: s.set_many(values))
        raw = link.run(lambda s: s.get_config())
        return jsonify(written={n: mb.value_text(n, v) for n, v in values.items()},
                       tape=f"family {values['tape_degree']}, ID {values['tape_id']} "
                            f"(0x{sq.poly_for_id(values['tape_degree'], values['tape_id']):X}), "
                            f"pitch {values['pitch']} um",
                       raw=raw, text={n: mb.value_text(n, v) for n, v in raw.items()})

    @app.post("/api/scan")
    def scan_start():
        data = body()
        return jsonify(scan.start(data.get("baud", "19200,9600,38400,57600,115200,4800,2400,1200"),
                                  data.get("parity", "E,N,O"), data.get("slaves", "1-247"),
                                  data.get("timeout", 0.05)))

    @app.post("/api/connect")
    def connect_to():
        data = body()
        slave, baud, parity = data.get("slave"), data.get("baud"), data.get("parity")
        if isinstance(slave, bool) or not isinstance(slave, int) or not 1 <= slave <= 247:
            raise Refused(f"slave must be 1..247 (got {slave!r})")
        if link.kind == "rtu":
            if isinstance(baud, bool) or not isinstance(baud, int) or not 50 <= baud <= 4_000_000:
                raise Refused(f"baud must be 50..4000000 (got {baud!r})")
            if parity not in ("E", "O", "N"):
                raise Refused(f"parity must be E, O or N (got {parity!r})")
        if not link.lock.acquire(timeout=5):
            raise Refused(f"the link is busy ({link.busy or 'another request'})", 503)
        try:
            if link.busy:
                raise Refused(f"the link is busy ({link.busy})", 503)
            link.close()
            link.slave = slave
            if link.kind == "rtu":
                link.baud, link.parity = baud, parity
        finally:
            link.lock.release()
        return jsonify(link=link.describe())

    return app
