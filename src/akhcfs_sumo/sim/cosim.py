"""libsumo coupling: starts SUMO (headless or sumo-gui), inserts the platoon, replays the head, reads the state.

One simulation per process (a second ``libsumo.start`` silently replaces the first): the first run of a process
starts SUMO, later runs ``load`` it again with the same options. Vehicles are added at their exact initial
positions and speeds with ``moveTo`` (SUMO's insertion checks would delay a follower at a 0.6 s headway).
The head and the AVs run with speed mode 0, so ``setSpeed(v)`` makes the next speed exactly ``v`` and the
position advance by ``v * dt``; humans are left to SUMO's IDM.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import Any

from akhcfs_sumo.config import Config
from akhcfs_sumo.errors import ConfigError, SumoError, UserError
from akhcfs_sumo.paths import SUMO_NET_DIR
from akhcfs_sumo.vehicles.idm import idm_params
from akhcfs_sumo.vehicles.platoon import PlatoonState

ROUTE_ID = "platoon_route"
LANE_ID = "road_0"
TYPE_OF = {"head": "leader", "H": "human", "A": "av"}
VIEW = "View #0"
"""sumo-gui's main view"""
SPEED_PARAM = "speed"
"""vehicle parameter holding the speed text that sumo-gui shows above each vehicle (:meth:`SumoPlatoon.show_overlay`)"""
TIME_POI = "sim_time"
"""id of the POI whose type text is the simulation time in sumo-gui's view"""

_ls: Any = None
_started = False
_gui_started = False


def libsumo_module() -> Any:
    """Import libsumo lazily, with a clear error if it is missing."""
    global _ls
    if _ls is None:
        try:
            import libsumo
        except ImportError as exc:
            raise SumoError(f"libsumo is not importable ({exc}); run `make setup` (it installs eclipse-sumo "
                            "and libsumo from PyPI)") from None
        _ls = libsumo
    return _ls


def vehicle_ids(scenario: str) -> list[str]:
    """SUMO ids: ``head`` then ``f1_A``, ``f2_H``, ... (position and kind readable in sumo-gui)."""
    return ["head"] + [f"f{i}_{c}" for i, c in enumerate(scenario, start=1)]


def net_files(net_dir: Path | None = None) -> dict[str, Path]:
    """The network, route and vehicle-type files of ``sumo_net/``; SumoError if any is missing."""
    d = Path(net_dir or SUMO_NET_DIR)
    files = {"net": d / "road.net.xml", "routes": d / "routes.rou.xml", "vtypes": d / "vtypes.add.xml",
             "gui": d / "gui-settings.xml", "roads_net": d / "roads.net.xml", "roads_routes": d / "roads.rou.xml"}
    for name, p in files.items():
        if not p.is_file():
            raise SumoError(f"SUMO {name} file {p} is missing (set AKHCFS_SUMO_NET or restore sumo_net/)")
    return files


@lru_cache(maxsize=4)
def road_length(net_path: str | None = None) -> float:
    """Length of the single lane [m], read from the built network."""
    p = Path(net_path) if net_path else net_files()["net"]
    m = re.search(r'<lane id="' + LANE_ID + r'"[^>]*length="([0-9.]+)"', p.read_text())
    if not m:
        raise SumoError(f"{p}: no lane {LANE_ID!r}; is this the akhcfs road network?")
    return float(m.group(1))


def sumo_binary(gui: bool) -> str:
    """Path of the ``sumo`` / ``sumo-gui`` binary from the eclipse-sumo wheel (or PATH); SumoError if absent."""
    name = "sumo-gui" if gui else "sumo"
    try:
        import sumo  # the eclipse-sumo wheel

        cand = Path(sumo.SUMO_HOME) / "bin" / name
        if cand.is_file():
            return str(cand)
    except ImportError:
        pass
    found = shutil.which(name)
    if not found:
        raise SumoError(f"SUMO binary {name!r} not found (eclipse-sumo wheel missing and not on PATH); "
                        "run `make setup`")
    return found


def sumo_args(gui: bool = False, cfg: Config | None = None, extra: list[str] | None = None,
              batch: bool = False) -> list[str]:
    """Command line of the co-simulation's SUMO (the same options as ``sumo_net/platoon.sumocfg``).

    ``batch`` loads the batch network (``roads.net.xml``: 64 copies of the road) instead of the single road.
    """
    cfg = cfg or Config()
    f = net_files()
    net, routes = (f["roads_net"], f["roads_routes"]) if batch else (f["net"], f["routes"])
    args = [
        "sumo-gui" if gui and sumo_binary(gui) else "sumo",
        "-n", str(net), "-r", str(routes), "-a", str(f["vtypes"]),
        "--step-length", repr(cfg.sim.dt),
        "--collision.action", "warn", "--collision.mingap-factor", "0", "--collision.check-junctions", "false",
        "--step-method.ballistic", "false", "--seed", "23423",
        "--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true",
    ]
    if gui:
        args += ["--gui-settings-file", str(f["gui"]), "--start", "true", "--quit-on-end", "true",
                 "--window-size", "1200,500"]
    return args + list(extra or [])


FCD_FORMATS = (".xml",)
"""File types of SUMO's FCD output as ``--fcd`` writes it"""


def check_fcd_path(path: str | Path) -> Path:
    """``path`` if it names an FCD file to write (``.xml``, not a folder); UserError otherwise. Writes nothing."""
    p = Path(path)
    if p.suffix.lower() not in FCD_FORMATS:
        raise UserError(f"--fcd {path}: SUMO's FCD output is XML; name the file with the extension .xml "
                        "(per-step trajectories as CSV: akhcfs plot --csv FILE)")
    if p.is_dir():
        raise UserError(f"--fcd {path}: is a folder; name a file")
    return p


def fcd_args(path: str | Path) -> list[str]:
    """SUMO options writing its FCD output (every vehicle's position, speed and acceleration per step) to ``path``.

    Pass them as ``extra_args`` of the SUMO backend (``make_backend("sumo", cfg, extra_args=fcd_args(p))``);
    SUMO completes the file when the simulation is closed. The file's folder is created here.
    """
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return ["--fcd-output", str(path), "--fcd-output.acceleration", "true"]


def start_simulation(ls: Any, args: list[str], gui: bool, cfg: Config) -> None:
    """Start the process's one libsumo simulation with ``args``, or ``load`` it again when one is running.

    A running simulation of the same kind (sumo or sumo-gui) is reloaded (a second ``start`` would silently
    replace it); switching kinds closes and starts. The config's vehicle parameters are then written into SUMO.
    """
    global _started, _gui_started
    try:
        if _started and _gui_started == gui:
            ls.load(args[1:])
        else:
            if _started:
                ls.close()
            if gui and not os.environ.get("DISPLAY"):
                raise SumoError("sumo-gui needs a display: set DISPLAY or run under Xvfb (xvfb-run)")
            ls.start(args)
            _started, _gui_started = True, gui
        if gui:
            _wait_for_gui_load(ls)
    except SumoError:
        raise
    except Exception as exc:
        _started = False
        raise SumoError(f"SUMO failed to start: {exc}") from None
    apply_types(ls, cfg)


def close_simulation(ls: Any) -> None:
    """Close the process's libsumo simulation if one is running (the next start begins a new one)."""
    global _started
    if _started:
        try:
            ls.close()
        finally:
            _started = False


def _wait_for_gui_load(ls: Any, timeout_s: float = 60.0) -> None:
    """sumo-gui loads the network and routes in a thread: wait until they are there."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        try:
            if ls.lane.getIDCount() > 0 and ROUTE_ID in ls.route.getIDList():
                return
        except Exception:  # not constructed yet
            pass
        time.sleep(0.05)
    raise SumoError(f"sumo-gui did not finish loading the network within {timeout_s:.0f} s")


def apply_types(ls: Any, cfg: Config) -> None:
    """Write the config's vehicle parameters into SUMO's vTypes (so config overrides reach SUMO)."""
    vt, c = ls.vehicletype, cfg
    for t in ("leader", "human", "av"):
        vt.setLength(t, c.vehicle.length)
    vt.setAccel("human", c.idm.accel)
    vt.setDecel("human", c.idm.decel)
    vt.setEmergencyDecel("human", c.idm.emergency_decel)
    vt.setMinGap("human", c.idm.min_gap)
    vt.setTau("human", c.idm.tau)
    vt.setMaxSpeed("human", c.idm.v_desired)


def check_sumo_config(cfg: Config) -> None:
    """ConfigError for settings SUMO cannot follow (a sub-stepping step length, an IDM exponent other than 4)."""
    idm_params(cfg)  # refuses a step length SUMO's IDM would integrate in sub-steps
    if cfg.idm.delta != 4.0:
        raise ConfigError("config key 'idm.delta': SUMO's IDM exponent is set in sumo_net/vtypes.add.xml "
                          "(delta=4); change it there and in the config together")


class SumoPlatoon:
    """The platoon inside the process's one libsumo simulation.

    ``reset`` (re)starts SUMO with the platoon at its initial state; ``step`` applies the head's and AVs' next
    speeds, advances SUMO by one step and reads the platoon back into the state.
    """

    def __init__(self, cfg: Config, gui: bool = False, extra_args: list[str] | None = None,
                 emissions: bool = False) -> None:
        self.cfg = cfg
        self.gui = gui
        self.emissions = emissions
        """accumulate SUMO's fuel and CO2 emission model per vehicle during the run (costs 2 reads/vehicle/step)"""
        self.fuel_mg: list[float] = []
        self.co2_mg: list[float] = []
        self.extra_args = list(extra_args or [])
        self.ids: list[str] = []
        self._av_ids: list[tuple[int, str]] = []
        self.ls = libsumo_module()
        check_sumo_config(cfg)

    def _start(self) -> None:
        start_simulation(self.ls, sumo_args(self.gui, self.cfg, self.extra_args), self.gui, self.cfg)

    def reset(self, state: PlatoonState, scenario: str, sumo_models: bool = False) -> None:
        """Start SUMO and insert the platoon exactly at ``state`` (positions, speeds).

        With ``sumo_models`` the AVs get SUMO's own CACC model instead of Python control (benchmark floor).
        """
        self._start()
        ls = self.ls
        self.ids = vehicle_ids(scenario)
        kinds = ["head", *scenario]
        types = dict(TYPE_OF, A="av_sumo") if sumo_models else TYPE_OF
        try:
            for vid, kind, x, v in zip(self.ids, kinds, state.x, state.v, strict=True):
                ls.vehicle.add(vid, ROUTE_ID, typeID=types[kind], depart="now", departLane="0",
                               departPos=repr(x), departSpeed=repr(v))
                ls.vehicle.moveTo(vid, LANE_ID, x)
                if kind == "head" or (kind == "A" and not sumo_models):
                    ls.vehicle.setSpeedMode(vid, 0)
        except Exception as exc:
            raise SumoError(f"SUMO refused to insert the platoon: {exc}") from None
        self._av_ids = [(i, vid) for i, (vid, kind) in enumerate(zip(self.ids, kinds, strict=True)) if kind == "A"]
        self._pos = ls.vehicle.getLanePosition
        self._spd = ls.vehicle.getSpeed
        self._set = ls.vehicle.setSpeed
        self._step = ls.simulationStep
        self._ncol: Callable[[], int] = ls.simulation.getCollidingVehiclesNumber
        self.fuel_mg = [0.0] * len(self.ids)
        self.co2_mg = [0.0] * len(self.ids)
        # the state SUMO holds now is the initial state
        for i, vid in enumerate(self.ids):
            state.x[i] = self._pos(vid)
            state.v[i] = self._spd(vid)

    def step(self, state: PlatoonState, head_v_next: float, v_next: list[float]) -> bool:
        """Apply next speeds (head: ``head_v_next``; AVs: ``v_next[i]``), step SUMO, read the state back.

        Non-AV entries of ``v_next`` are ignored (humans follow SUMO's IDM). The performed accelerations of
        the head and the humans are set to ``(v_{k+1} - v_k) / dt``; the AVs' (the lag state) are left to the
        caller. Returns True when SUMO reported a collision during the step.
        """
        ids, setspeed = self.ids, self._set
        setspeed(ids[0], head_v_next)
        for i, vid in self._av_ids:
            setspeed(vid, v_next[i])
        try:
            self._step()
        except Exception as exc:
            raise SumoError(f"SUMO failed at step {state.k}: {exc}") from None
        pos, spd = self._pos, self._spd
        x, v, a, dt = state.x, state.v, state.a, state.dt
        is_av = state.is_av
        for i, vid in enumerate(ids):
            vn = spd(vid)
            if not is_av[i]:
                a[i] = (vn - v[i]) / dt
            v[i] = vn
            x[i] = pos(vid)
        state.k += 1
        if self.emissions:
            fuel, co2 = self.ls.vehicle.getFuelConsumption, self.ls.vehicle.getCO2Emission
            for i, vid in enumerate(ids):  # SUMO reports mg/s over the last step
                self.fuel_mg[i] += fuel(vid) * dt
                self.co2_mg[i] += co2(vid) * dt
        return self._ncol() > 0

    def place_head(self, state: PlatoonState, x: float) -> None:
        """Move the head to ``x`` on the road (``moveTo``: at once, keeping its speed) and read its position back."""
        head = self.ids[0]
        try:
            self.ls.vehicle.moveTo(head, LANE_ID, float(x))
        except Exception as exc:
            raise SumoError(f"SUMO refused to move the head to {x:.2f} m at step {state.k}: {exc}") from None
        state.x[0] = self._pos(head)

    def energy(self) -> dict[str, Any] | None:
        """Fuel [mg] and CO2 [mg] per vehicle (head first) accumulated since reset, and SUMO's emission class.

        None unless built with ``emissions=True``.
        """
        if not self.emissions:
            return None
        cls = self.ls.vehicletype.getEmissionClass("human") if self.ids else ""
        return {"fuel_mg": list(self.fuel_mg), "co2_mg": list(self.co2_mg), "emission_class": cls}

    def run_floor(self, head_v_next: list[float]) -> int:
        """Benchmark floor: only replay the head and step SUMO (every follower on SUMO's models); returns steps."""
        setspeed, step, head = self._set, self._step, self.ids[0]
        for v in head_v_next:
            setspeed(head, v)
            step()
        return len(head_v_next)

    @property
    def road_length(self) -> float:
        """Length of the network's single lane [m]."""
        return road_length()

    def collisions(self) -> list[tuple[str, str]]:
        """(collider, victim) pairs SUMO reported in the last step."""
        return [(c.collider, c.victim) for c in self.ls.simulation.getCollisions()]

    def colliding_followers(self) -> list[int]:
        """Platoon indices of the colliders SUMO reported in the last step (vehicles of this platoon only)."""
        index = {vid: i for i, vid in enumerate(self.ids)}
        return [index[c] for c, _ in self.collisions() if c in index]

    def screenshot(self, path: str | Path) -> None:
        """Ask sumo-gui for a PNG of the main view (written at the end of the next step)."""
        self.ls.gui.screenshot(VIEW, str(path))

    def show_overlay(self, state: PlatoonState) -> None:
        """In sumo-gui, label the view with the simulation time and every vehicle with its speed.

        Each vehicle's speed goes into its parameter :data:`SPEED_PARAM` (``12.3 m/s``), which
        ``sumo_net/gui-settings.xml`` shows above the vehicle (``vehicleText``); the time ``t = 12.3 s`` (the
        event's time, step k times dt) is the type of an invisible POI :data:`TIME_POI` kept at the upper left of
        the view (``poiType``). Call it after :meth:`center_view` every step; nothing happens without the GUI.
        """
        if not self.gui or not self.ids:
            return
        ls = self.ls
        for vid, v in zip(self.ids, state.v, strict=True):
            ls.vehicle.setParameter(vid, SPEED_PARAM, f"{v:.1f} m/s")
        (x0, _), (x1, y1) = ls.gui.getBoundary(VIEW)
        x, y = x0 + 0.06 * (x1 - x0), y1 - 0.03 * (x1 - x0)
        text = f"t = {state.k * state.dt:.1f} s"
        if TIME_POI in ls.poi.getIDList():
            ls.poi.setType(TIME_POI, text)
            ls.poi.setPosition(TIME_POI, x, y)
        else:
            ls.poi.add(TIME_POI, x, y, (0, 0, 0, 0), poiType=text, layer=100, width=0.1, height=0.1)

    def center_view(self, state: PlatoonState, zoom: float = 2500.0) -> None:
        """In sumo-gui, centre the view on the middle of the platoon (call every step to follow it)."""
        if self.gui:
            gui = self.ls.gui
            mid = 0.5 * (state.x[0] + state.x[-1]) - 0.5 * state.length
            _, y = self.ls.vehicle.getPosition(self.ids[0])
            gui.setOffset(VIEW, mid, y)
            gui.setZoom(VIEW, zoom)

    def close_gui(self, timeout_s: float = 20.0, note: str = "") -> None:
        """Close a sumo-gui simulation (completing its outputs), never waiting for ever: see :func:`gui_nudger`.

        libsumo's close() joins sumo-gui's event thread, which may be asleep waiting for an X event and then
        never sees the request to stop (SUMO 1.28 under Xvfb, about one close in ten; the close holds the
        interpreter, so no Python thread or signal handler can help). A helper process wakes that thread with X
        events while the close runs and, should it still not end within ``timeout_s``, writes ``note`` to stderr
        and ends this process (SIGKILL, exit status 137).
        """
        helper = subprocess.Popen([sys.executable, "-c", "from akhcfs_sumo.sim.cosim import gui_nudger; gui_nudger()",
                                   str(os.getpid()), repr(float(timeout_s)), note], stdin=subprocess.DEVNULL)
        try:
            self.close()
        finally:
            helper.kill()
            helper.wait()

    def close(self) -> None:
        """Close SUMO (the next reset starts it again)."""
        close_simulation(self.ls)


class _XExpose(ctypes.Structure):
    """Xlib's XExposeEvent (the fields up to ``count``; sent inside a 192-byte XEvent)."""

    _fields_ = [("type", ctypes.c_int), ("serial", ctypes.c_ulong), ("send_event", ctypes.c_int),
                ("display", ctypes.c_void_p), ("window", ctypes.c_ulong), ("x", ctypes.c_int), ("y", ctypes.c_int),
                ("width", ctypes.c_int), ("height", ctypes.c_int), ("count", ctypes.c_int),
                ("pad", ctypes.c_char * 192)]


class _XClassHint(ctypes.Structure):
    """Xlib's XClassHint (WM_CLASS)."""

    _fields_ = [("res_name", ctypes.c_char_p), ("res_class", ctypes.c_char_p)]


GUI_WM_CLASS = b"sumo-gui"
"""WM_CLASS of sumo-gui's windows (the ones :func:`gui_nudger` sends Expose events to)"""


def _sumo_gui_windows(x11: Any, display: int) -> list[int]:
    """The ids of every window on ``display`` whose WM_CLASS class is :data:`GUI_WM_CLASS`."""
    out: list[int] = []
    stack = [x11.XDefaultRootWindow(display)]
    while stack:
        win = stack.pop()
        hint = _XClassHint()
        if x11.XGetClassHint(display, win, ctypes.byref(hint)) and GUI_WM_CLASS in (hint.res_class, hint.res_name):
            out.append(win)
        root, parent = ctypes.c_ulong(), ctypes.c_ulong()
        children, n = ctypes.POINTER(ctypes.c_ulong)(), ctypes.c_uint()
        if x11.XQueryTree(display, win, ctypes.byref(root), ctypes.byref(parent), ctypes.byref(children),
                          ctypes.byref(n)) and children:
            stack.extend(children[i] for i in range(n.value))
            x11.XFree(children)
    return out


def _open_x11() -> tuple[Any, int] | None:
    """libX11 and a connection to ``$DISPLAY`` (None where either is missing)."""
    name = ctypes.util.find_library("X11") or "libX11.so.6"
    try:
        x11 = ctypes.CDLL(name)
    except OSError:
        return None
    x11.XOpenDisplay.restype, x11.XOpenDisplay.argtypes = ctypes.c_void_p, [ctypes.c_char_p]
    x11.XDefaultRootWindow.restype, x11.XDefaultRootWindow.argtypes = ctypes.c_ulong, [ctypes.c_void_p]
    x11.XGetClassHint.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.POINTER(_XClassHint)]
    x11.XQueryTree.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.POINTER(ctypes.c_ulong),
                               ctypes.POINTER(ctypes.c_ulong), ctypes.POINTER(ctypes.POINTER(ctypes.c_ulong)),
                               ctypes.POINTER(ctypes.c_uint)]
    x11.XSendEvent.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_int, ctypes.c_long,
                               ctypes.POINTER(_XExpose)]
    x11.XFlush.argtypes = [ctypes.c_void_p]
    x11.XFree.argtypes = [ctypes.c_void_p]
    display = x11.XOpenDisplay(None)
    return (x11, display) if display else None


def gui_nudger(argv: list[str] | None = None) -> None:
    """The helper process of :meth:`SumoPlatoon.close_gui`: ``PARENT_PID TIMEOUT_S NOTE`` (default ``sys.argv``).

    After 0.3 s (a close that works is over by then and this process is killed), it sends an Expose event to
    every sumo-gui window every 0.2 s, which wakes sumo-gui's event thread so that it sees the close; at the
    timeout it writes NOTE to stderr and kills the parent. Without libX11 or a display it only keeps the time.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    parent, deadline = int(args[0]), time.monotonic() + float(args[1])
    note = args[2] if len(args) > 2 else ""
    time.sleep(0.3)
    x = _open_x11()
    while time.monotonic() < deadline:
        if x is not None:
            x11, display = x
            for win in _sumo_gui_windows(x11, display):
                ev = _XExpose(type=12, send_event=1, display=display, window=win, width=1, height=1)  # Expose
                x11.XSendEvent(display, win, 0, 1 << 15, ctypes.byref(ev))  # ExposureMask
            x11.XFlush(display)
        time.sleep(0.2)
    if note:
        sys.stderr.write(note + "\n")
        sys.stderr.flush()
    os.kill(parent, signal.SIGKILL)
