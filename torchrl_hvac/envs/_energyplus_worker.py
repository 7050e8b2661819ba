"""The EnergyPlus worker process: one EnergyPlus state at a time, in this process's main thread.

Started by :class:`~torchrl_hvac.envs.energyplus.EnergyPlusBuildingEnv` as
``python _energyplus_worker.py FD`` with one end of a socket pair, it imports nothing but the
standard library and ``pyenergyplus`` (no torch, so it starts in a fraction of a second and
needs no ``if __name__ == "__main__"`` guard in the user's script). Messages are tuples:

* env → worker: ``("run", spec)`` with ``spec`` a dict (``model_path``, ``weather_path``,
  ``output_dir``, ``actuators`` as ``(component, control, key)``, ``readings`` as
  ``(variable, key)``, ``start_temperatures`` as ``(zone, °C)``: during the warm-up days the
  zone thermostats hold these, so the run period starts from them); ``("act", values,
  minutes)``; ``("loop", on_above, off_below, top, supply, was_on, minutes)``, the env's
  per-minute setpoint loop run here (each zone's airflow ``top`` at supply temperature
  ``supply`` when on, on above ``on_above``, off below ``off_below``, as before in between, on
  the zone's reading rounded to float32 as the env compares it), whose rows end with the
  minute's airflows; ``("stop",)``; ``("close",)``.
* worker → env: ``("ready", readings)`` when the run period's warm-up is complete,
  ``("missing", lines)`` when handles do not resolve, ``("rows", [readings per minute])``
  after each ``act``, and ``("ended", code)`` / ``("failed", code)`` when a run returns
  (``failed``: it never reached the run period).
"""

import struct
import sys
import time
from multiprocessing.connection import Connection

KIND_RUN_PERIOD_WEATHER = 3  # EnergyPlus KindOfSim::RunPeriodWeather
SPIN_S = 0.002


def spin(conn, seconds: float) -> None:
    """Polls ``conn`` for up to ``seconds`` before a blocking read. The answer usually comes
    within a millisecond, and waking a process that sleeps in ``recv`` costs a few hundred µs
    here, a third of a control step's simulation; the env asks for it only while every worker
    and the env itself can have a core of their own (``spin_s`` in the run's spec)."""
    deadline = time.perf_counter() + seconds
    while not conn.poll() and time.perf_counter() < deadline:
        pass


def resolve_handles(api, state, spec: dict, handles: dict) -> list[str]:
    """Fills ``handles``; returns one line per missing handle, saying what the model has."""
    handles["actuators"] = [
        api.exchange.get_actuator_handle(state, component, control, key)
        for component, control, key in spec["actuators"]
    ]
    handles["readings"] = [
        api.exchange.get_variable_handle(state, name, key) for name, key in spec["readings"]
    ]
    if min(handles["actuators"] + handles["readings"], default=0) >= 0:
        return []
    available = api.exchange.get_api_data(state)
    actuators, variables = {}, {}
    for point in available:
        if point.what == "Actuator":
            actuators.setdefault((point.name, point.type), []).append(point.key)
        elif point.what == "OutputVariable":
            variables.setdefault(point.name, []).append(point.key)
    lines = []
    for (component, control, key), handle in zip(
        spec["actuators"], handles["actuators"], strict=True
    ):
        if handle >= 0:
            continue
        keys = sorted(actuators.get((component, control), []))
        has = (
            f"it has that actuator for {keys}"
            if keys
            else f"it has no {component} / {control} actuator; its actuator types are "
            f"{sorted({name for name, _ in actuators})}"
        )
        lines.append(f"actuator {component} / {control} for {key!r}: {has}")
    for (name, key), handle in zip(spec["readings"], handles["readings"], strict=True):
        if handle >= 0:
            continue
        keys = sorted(variables.get(name, []))
        has = f"it reports it for {keys}" if keys else "the model does not report it"
        lines.append(f"variable {name} for {key!r}: {has}")
    return lines


class Episode:
    """One EnergyPlus run: its state, callbacks and the exchange with the env.

    Three callbacks: at the start of the run period's environment the thermostats are set to
    hold the start temperatures through warm-up; when warm-up completes the handles are
    resolved, the env gets its first readings and the first command; after that, one callback
    per timestep (end of zone timestep, after reporting) reads the row and, at the end of a
    block, hands the rows over and waits for the next command. The per-minute path touches only
    pre-resolved handles and EnergyPlus's raw C getter.
    """

    def __init__(self, api, conn, spec: dict):
        self.api, self.conn, self.spec = api, conn, spec
        self.started = self.finished = False
        self.left = 0
        self.rows: list[list[float]] = []
        self.handles: dict = {}
        self.pending = None  # a command that arrived mid-run and belongs to the serve loop
        self._get = api.exchange.api.getVariableValue  # the C function, no argument checks
        self._readings: tuple[int, ...] = ()
        self.last: list[float] = []  # the newest readings
        self.loop = None  # (on_above, off_below, top, supply, on) while a "loop" block runs

    def read(self, state) -> list[float]:
        get = self._get
        return [get(state, h) for h in self._readings]

    def wait_command(self, state) -> None:
        spin(self.conn, self.spec.get("spin_s", 0.0))
        command = self.conn.recv()
        if command[0] not in ("act", "loop"):  # "stop" ends this run; the rest waits
            self.pending = None if command[0] == "stop" else command
            self.finished = True
            self.api.runtime.stop_simulation(state)
            return
        if command[0] == "loop":
            on_above, off_below, top, supply, on, self.left = command[1:]
            self.loop, self.rows = (on_above, off_below, top, supply, list(on)), []
            self.switch(state)
            return
        values, self.left, self.rows, self.loop = command[1], command[2], [], None
        self.actuate(state, values)

    def actuate(self, state, values) -> None:
        # EMS actuator values persist until reset: set them once per command (or, in a loop,
        # per minute), and they drive every timestep that follows.
        for handle, value in zip(self.handles["actuators"], values, strict=True):
            self.api.exchange.set_actuator_value(state, handle, value)

    def switch(self, state) -> None:
        """The loop's next minute: each zone's deadband on its newest reading."""
        on_above, off_below, top, supply, on = self.loop
        for zone, reading in enumerate(self.last[: len(on)]):
            reading = struct.unpack("f", struct.pack("f", reading))[0]
            on[zone] = reading > on_above[zone] or (on[zone] and not reading < off_below[zone])
        self.actuate(state, [v for z, m in enumerate(top) for v in (m * on[z], supply)])

    def new_environment(self, state) -> None:
        """Before warm-up: the thermostats hold the env's start temperatures (±0.25 K)."""
        exchange = self.api.exchange
        if exchange.kind_of_sim(state) != KIND_RUN_PERIOD_WEATHER or "start" in self.handles:
            return
        self.handles["start"] = []
        for zone, value in self.spec.get("start_temperatures") or ():
            for control, offset in (("Cooling Setpoint", 0.25), ("Heating Setpoint", -0.25)):
                handle = exchange.get_actuator_handle(
                    state, "Zone Temperature Control", control, zone
                )
                if handle >= 0:
                    exchange.set_actuator_value(state, handle, value + offset)
                    self.handles["start"].append(handle)

    def warmup_complete(self, state) -> None:
        """The run period begins: release the thermostats, report, take the first command."""
        exchange = self.api.exchange
        if self.started or self.finished or exchange.kind_of_sim(state) != KIND_RUN_PERIOD_WEATHER:
            return
        self.started = True
        for handle in self.handles.get("start", []):
            exchange.reset_actuator(state, handle)
        missing = resolve_handles(self.api, state, self.spec, self.handles)
        if missing:
            self.finished = True
            self.conn.send(("missing", missing))
            self.api.runtime.stop_simulation(state)
            return
        self._readings = tuple(self.handles["readings"])
        self.last = self.read(state)
        self.conn.send(("ready", self.last))
        self.wait_command(state)

    def end(self, state) -> None:
        if self.left <= 0:  # warm-up, or a run that is finishing
            return
        self.last = self.read(state)
        self.left -= 1
        if self.loop is None:
            self.rows.append(self.last)
        else:
            _, _, top, _, on = self.loop
            self.rows.append(self.last + [m * z_on for m, z_on in zip(top, on, strict=True)])
            if self.left:
                self.switch(state)
        if self.left == 0:
            self.conn.send(("rows", self.rows))
            self.wait_command(state)

    def run(self) -> int:
        api, spec = self.api, self.spec
        state = api.state_manager.new_state()
        api.runtime.set_console_output_status(state, False)
        for name, key in spec["readings"]:
            api.exchange.request_variable(state, name, key)
        api.runtime.callback_begin_new_environment(state, self.new_environment)
        api.runtime.callback_after_new_environment_warmup_complete(state, self.warmup_complete)
        api.runtime.callback_end_zone_timestep_after_zone_reporting(state, self.end)
        code = api.runtime.run_energyplus(
            state, ["-d", spec["output_dir"], "-w", spec["weather_path"], spec["model_path"]]
        )
        api.state_manager.delete_state(state)
        return code


def serve(conn) -> None:
    """Answers ``run`` requests until ``close``."""
    from pyenergyplus.api import EnergyPlusAPI

    api = EnergyPlusAPI()
    pending = None
    while True:
        message = pending if pending is not None else conn.recv()
        pending = None
        if message[0] == "close":
            return
        if message[0] != "run":
            continue
        episode = Episode(api, conn, message[1])
        code = episode.run()
        pending = episode.pending
        conn.send(("ended" if episode.started else "failed", code))


if __name__ == "__main__":
    connection = Connection(int(sys.argv[1]))
    try:
        serve(connection)
    except (EOFError, OSError, KeyboardInterrupt):
        pass
    finally:
        connection.close()
